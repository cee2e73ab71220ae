"""Label a recorded LeRobotDataset: its ``action`` becomes the 21-D ACP action (SPEC 5/6).

Two source layouts are accepted:
- the contract layout (``features.py``): 22-D ``observation.state`` with the 2-D
  ``observation.wrench_block`` / ``observation.wrench_window`` features (the sim, ``LeRobotDataset.create``);
- the raw layout of ``lerobot-record`` and ``umift convert``: the per-frame wrench block flattened
  into ``observation.state`` after the 22 state values (``features.raw_state_names``), because
  lerobot-record stores only named floats. It is restored to the contract layout: 22-D state,
  ``observation.wrench_block`` and the policy's ``observation.wrench_window``.

Everything else is kept as recorded (videos are copied, not re-encoded); ``action`` is replaced by
the labels and the DP baseline's 10-D position action is written beside it as ``action.position``.
Statistics of every new feature are computed here.

The full-rate ``observation.wrench_block`` is left out of the labelled copy unless asked for
(``keep_wrench_block``): the labelled dataset is what ``lerobot-train`` reads, LeRobot fetches every
``observation.*`` feature at every observation step of every sample, and its row formatting pays
for every column on each fetch. The 72 x 13 block, which no policy reads, doubled the loader's
cost (29 -> 16 ms a sample on 2837 wiping frames). The source dataset keeps the block, so
nothing recorded is lost: ``umift plot-episode`` reads it there.
"""

from __future__ import annotations

import dataclasses
import logging
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_umift import features as F
from lerobot_umift.data.wrench_frames import AUTO, finger_geometry, resolve_wrench_frames, write_wrench_frames
from lerobot_umift.labels.acp import AcpLabelConfig, EpisodeLabels, label_episode
from lerobot_umift.recording.alignment import unblock, wrench_window

LABEL_COMMAND_HINT = (
    "record with `lerobot-record --robot.type=umi_ft_handheld --teleop.type=umi_ft_handheld ...`, convert public "
    "UMI-FT data with `umift convert ...`, or write the features.py contract (22-D observation.state named "
    "features.STATE_NAMES)"
)


logger = logging.getLogger(__name__)


class MissingFeaturesError(ValueError):
    """A dataset lacks the features a step needs; the message names them and the command that makes them."""


class DatasetNotFoundError(FileNotFoundError):
    """A ``--root`` that holds no LeRobot dataset."""


def check_dataset_root(root: str | Path | None, flag: str = "--root") -> None:
    """Refuse a local dataset folder without ``meta/info.json`` before LeRobot looks for it on the Hub (and
    creates the folder); ``None`` (a Hub dataset in the cache) passes."""
    if root is not None and not (Path(root) / "meta" / "info.json").is_file():
        raise DatasetNotFoundError(
            f"no LeRobot dataset at {flag} {root} (no meta/info.json): pass the folder that umift sim-record, "
            "lerobot-record (--dataset.root) or umift convert wrote"
        )


@dataclass(frozen=True)
class SourceTable:
    """The columns of a source dataset the labels need, one row per frame in on-disk order."""

    state: np.ndarray  # (N, 22)
    block: np.ndarray | None  # (N, rows, 13) or None
    episode: np.ndarray  # (N,)
    frame: np.ndarray  # (N,)
    timestamp: np.ndarray  # (N,)
    raw_layout: bool  # the block came flattened in observation.state


def _column(hf_dataset, key: str) -> np.ndarray:
    return np.asarray(hf_dataset.with_format("numpy")[key])


def raw_block_rows(dataset_features: dict[str, dict]) -> int:
    """Wrench-block rows flattened into ``observation.state`` (0 for the contract layout); raises if neither."""
    if "observation.state" not in dataset_features:
        raise MissingFeaturesError(f"dataset is missing ['observation.state']: {LABEL_COMMAND_HINT}")
    names = dataset_features["observation.state"].get("names")
    if names is None:
        shape = tuple(dataset_features["observation.state"]["shape"])
        if shape == (F.STATE_DIM,):
            return 0
        raise MissingFeaturesError(f"observation.state has shape {shape} and no names: {LABEL_COMMAND_HINT}")
    names = list(names)
    if names == list(F.STATE_NAMES):
        return 0
    try:
        rows = F.block_rows_from_names(names)
    except ValueError:
        rows = -1
    if rows <= 0 or names != list(F.raw_state_names(rows)):
        raise MissingFeaturesError(
            f"observation.state names {names[:4]}... are neither the UMI-FT state features.STATE_NAMES nor the raw "
            f"recording layout features.raw_state_names(rows): {LABEL_COMMAND_HINT}"
        )
    return rows


def read_source(hf_dataset, dataset_features: dict[str, dict]) -> SourceTable:
    """The state, wrench block and frame indexing of a loaded dataset table, in the contract layout."""
    rows = raw_block_rows(dataset_features)
    state = _column(hf_dataset, "observation.state").astype(float)
    block = None
    if rows:
        state, block = F.split_raw_state(state, rows)
    elif F.WRENCH_BLOCK_KEY in dataset_features:
        block = _column(hf_dataset, F.WRENCH_BLOCK_KEY).astype(float)
        if block.ndim != 3 or block.shape[-1] != len(F.WRENCH_BLOCK_NAMES):
            raise MissingFeaturesError(
                f"{F.WRENCH_BLOCK_KEY} has shape {block.shape[1:]}, expected (rows, {len(F.WRENCH_BLOCK_NAMES)})"
            )
    return SourceTable(
        state=state,
        block=block,
        episode=_column(hf_dataset, "episode_index").astype(int),
        frame=_column(hf_dataset, "frame_index").astype(int),
        timestamp=_column(hf_dataset, "timestamp").astype(float),
        raw_layout=bool(rows),
    )


def _episode_rows(table: SourceTable) -> dict[int, np.ndarray]:
    out = {}
    for episode_index in np.unique(table.episode):
        rows = np.flatnonzero(table.episode == episode_index)
        out[int(episode_index)] = rows[np.argsort(table.frame[rows], kind="stable")]
    return out


def _stream(table: SourceTable, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The episode's full-rate wrench stream (times, (N, 12) values) from its blocks (``rows`` in frame order), or None if empty.

    Times increase in recorded order, also after a late frame (``alignment.unblock``).
    """
    if table.block is None:
        return None
    times, values = unblock(table.block[rows], table.timestamp[rows])
    valid = np.isfinite(times) & np.all(np.isfinite(values), axis=1)
    if not valid.any():
        return None
    # unblock keeps the recorded order; the stable sort only settles float32 rounding ties at block edges
    order = np.argsort(times[valid], kind="stable")
    return times[valid][order], values[valid][order]


def label_table(table: SourceTable, config: AcpLabelConfig) -> dict[int, EpisodeLabels]:
    """Labels of every episode, keyed by episode index (frames in frame order)."""
    labels: dict[int, EpisodeLabels] = {}
    for episode_index, rows in _episode_rows(table).items():
        state = table.state[rows]
        pose = state[:, F.STATE_SLICES["tcp_pose9"]]
        width = state[:, F.STATE_SLICES["gripper_width_m"]][:, 0]
        times = table.timestamp[rows]
        stream = _stream(table, rows)
        if stream is not None:
            sample_times, values = stream
            labels[episode_index] = label_episode(
                pose, width, values[:, :6], values[:, 6:], frame_times_s=times, sample_times_s=sample_times, config=config
            )
        else:
            # No full-rate stream recorded: fall back to the per-frame wrenches of observation.state.
            labels[episode_index] = label_episode(
                pose,
                width,
                state[:, F.STATE_SLICES["wrench_left"]],
                state[:, F.STATE_SLICES["wrench_right"]],
                frame_times_s=times,
                config=config,
            )
    return labels


def label_episodes_of(hf_dataset, dataset_features: dict[str, dict], config: AcpLabelConfig) -> dict[int, EpisodeLabels]:
    """Labels of every episode of a loaded dataset table, keyed by episode index."""
    return label_table(read_source(hf_dataset, dataset_features), config)


def policy_windows(table: SourceTable) -> np.ndarray:
    """The policy's (32, 12) force window at every frame, rebuilt from the full-rate stream (raw layout)."""
    windows = np.zeros((table.state.shape[0], F.WRENCH_WINDOW_LENGTH, 12), dtype=np.float32)
    for rows in _episode_rows(table).values():
        stream = _stream(table, rows)
        for row in rows:
            if stream is None:
                # Only the per-frame wrench exists: hold it over the window.
                windows[row] = np.concatenate(
                    [table.state[row, F.STATE_SLICES["wrench_left"]], table.state[row, F.STATE_SLICES["wrench_right"]]]
                )
            else:
                windows[row] = wrench_window(stream[0], stream[1], table.timestamp[row])
    return windows


def _stats_of(values: dict[str, np.ndarray], features: dict[str, dict], episode: np.ndarray) -> dict:
    """LeRobot stats of new numeric features; 2-D features get stats per last axis over finite rows."""
    from lerobot.datasets.compute_stats import aggregate_stats, compute_episode_stats

    per_episode = []
    for e in np.unique(episode):
        data = {}
        for key, array in values.items():
            chunk = array[episode == e]
            if chunk.ndim == 3:
                flat = chunk.reshape(-1, chunk.shape[-1])
                chunk = flat[np.all(np.isfinite(flat), axis=1)]
                if chunk.size == 0:
                    chunk = np.zeros((1, flat.shape[-1]), dtype=flat.dtype)
            data[key] = chunk
        per_episode.append(compute_episode_stats(data, {k: features[k] for k in values}))
    return aggregate_stats(per_episode)


def label_dataset(
    repo_id: str,
    root: str | Path | None,
    output_repo_id: str,
    output_root: str | Path,
    config: AcpLabelConfig | None = None,
    keep_wrench_block: bool = False,
    wrench_frames: str | None = AUTO,
):
    """Write a labelled copy of dataset ``repo_id`` at ``output_root``; returns the new LeRobotDataset.

    ``keep_wrench_block`` also writes the full-rate ``observation.wrench_block`` into the copy (off by
    default: it slows training and stays in the source dataset; see the module docstring).
    ``wrench_frames`` picks the sensor-to-TCP transforms (``data.wrench_frames``): ``auto`` takes the
    frames the source records (``umift`` where it records none), a name overrides the record (with
    a warning where they differ), None keeps ``config.geometry`` as given. The frames used are
    recorded in the labelled copy.
    """
    from lerobot.datasets.dataset_tools import modify_features
    from lerobot.datasets.io_utils import write_stats
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    config = config or AcpLabelConfig()
    output_root = Path(output_root)
    if output_root.exists():
        raise FileExistsError(f"output root {output_root} already exists: choose a new --output-root or delete it")
    check_dataset_root(root)
    source = LeRobotDataset(repo_id, root=root)
    if F.POSITION_ACTION_KEY in source.meta.features or source.meta.features["action"].get("names") == list(F.ACP_ACTION_NAMES):
        raise MissingFeaturesError(
            f"{source.root} is already labelled (it holds {F.POSITION_ACTION_KEY} and the 21-D ACP action that umift label "
            "writes): train on it with lerobot-train --dataset.root=..., or label the recording it came from"
        )
    if wrench_frames is not None:
        frames, recorded = resolve_wrench_frames(wrench_frames, source.root)
        if recorded is not None and frames != recorded:
            logger.warning(
                "%s records its wrenches in the %r frames; labelling them with the %r frames as asked (--wrench-frames)",
                source.root, recorded, frames,
            )
        config = dataclasses.replace(config, geometry=finger_geometry(frames))
    table = read_source(source.hf_dataset, source.meta.features)
    labels = label_table(table, config)
    # modify_features takes arrays in on-disk row order, which is the loaded table's order.
    acp_action = np.stack([labels[e].acp_action()[f] for e, f in zip(table.episode, table.frame)])
    position_action = np.stack([labels[e].position_action()[f] for e, f in zip(table.episode, table.frame)])

    first: dict[str, tuple[np.ndarray, dict]] = {
        F.POSITION_ACTION_KEY: (
            position_action,
            {"dtype": "float32", "shape": (F.POSITION_ACTION_DIM,), "names": list(F.POSITION_ACTION_NAMES)},
        )
    }
    second: dict[str, tuple[np.ndarray, dict]] = {
        "action": (acp_action, {"dtype": "float32", "shape": (F.ACP_ACTION_DIM,), "names": list(F.ACP_ACTION_NAMES)})
    }
    remove = [key for key in ("action", F.POSITION_ACTION_KEY) if key in source.meta.features]
    if table.raw_layout:
        remove.append("observation.state")
        second["observation.state"] = (
            table.state.astype(np.float32),
            {"dtype": "float32", "shape": (F.STATE_DIM,), "names": list(F.STATE_NAMES)},
        )
        restored = {F.WRENCH_WINDOW_KEY: policy_windows(table)}
        if keep_wrench_block:
            restored[F.WRENCH_BLOCK_KEY] = table.block
        for key, array in restored.items():
            if key in source.meta.features:
                remove.append(key)
            first[key] = (array.astype(np.float32), {"dtype": "float32", "shape": tuple(array.shape[1:]), "names": None})
    elif F.WRENCH_WINDOW_KEY not in source.meta.features:
        raise MissingFeaturesError(
            f"dataset is missing ['{F.WRENCH_WINDOW_KEY}'] (and has no raw wrench block to rebuild it from): "
            f"{LABEL_COMMAND_HINT}"
        )
    if not keep_wrench_block and F.WRENCH_BLOCK_KEY in source.meta.features:  # a contract-layout source
        remove.append(F.WRENCH_BLOCK_KEY)

    scratch = Path(tempfile.mkdtemp(prefix="umift-label-", dir=output_root.parent if output_root.parent.exists() else None))
    try:
        # modify_features cannot replace a feature in place: drop the old ones first, then add the new ones.
        stage = modify_features(
            source, add_features=first, remove_features=remove, output_dir=scratch / "stage", repo_id=output_repo_id
        )
        labelled = modify_features(stage, add_features=second, output_dir=output_root, repo_id=output_repo_id)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    added = {key: value for key, (value, _) in {**first, **second}.items()}
    stats = dict(labelled.meta.stats or {})
    stats.update(_stats_of(added, labelled.meta.features, table.episode))
    write_stats(stats, output_root)
    if wrench_frames is not None:
        write_wrench_frames(output_root, frames)
    return LeRobotDataset(output_repo_id, root=output_root)
