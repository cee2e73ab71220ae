"""`umift label` on a real tiny on-disk LeRobotDataset, read back with LeRobot's loader."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lerobot_umift import features as F
from lerobot_umift.labels import AcpLabelConfig
from lerobot_umift.labels.dataset import MissingFeaturesError, label_dataset, label_episodes_of
from lerobot_umift.labels.synthetic import write_dataset


@pytest.fixture(scope="module")
def raw_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("raw") / "ds"
    write_dataset(root, repo_id="local/raw", n_episodes=2, n_frames=20)
    return root


def test_label_command_round_trip(raw_dataset, tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_umift.cli import main

    out_root = tmp_path / "labelled"
    assert main(["label", "local/raw", "--root", str(raw_dataset), "--output-repo-id", "local/lab", "--output-root", str(out_root)]) == 0
    source = LeRobotDataset("local/raw", root=raw_dataset)
    labelled = LeRobotDataset("local/lab", root=out_root)
    assert labelled.meta.features["action"]["names"] == list(F.ACP_ACTION_NAMES)
    assert labelled.meta.features[F.POSITION_ACTION_KEY]["names"] == list(F.POSITION_ACTION_NAMES)
    assert labelled.meta.total_episodes == 2 and len(labelled) == len(source)
    for key in ("observation.state", F.WRENCH_WINDOW_KEY, F.RGB_KEY, F.DEPTH_KEY):
        assert labelled.meta.features[key]["shape"] == source.meta.features[key]["shape"]
    # The full-rate block stays in the source only: the loader would fetch it with every sample.
    assert F.WRENCH_BLOCK_KEY in source.meta.features
    assert F.WRENCH_BLOCK_KEY not in labelled.meta.features and F.WRENCH_BLOCK_KEY not in labelled.meta.stats
    assert F.WRENCH_BLOCK_KEY not in labelled[0]

    expected = label_episodes_of(source.hf_dataset, source.meta.features, AcpLabelConfig())
    stiffness = []
    for index in (0, 7, 19, 20, 33):
        sample, original = labelled[index], source[index]
        episode, frame = int(sample["episode_index"]), int(sample["frame_index"])
        np.testing.assert_allclose(sample["action"].numpy(), expected[episode].acp_action()[frame], rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(sample[F.POSITION_ACTION_KEY].numpy(), original["action"].numpy(), atol=1e-6)
        torch.testing.assert_close(sample[F.RGB_KEY], original[F.RGB_KEY])
        torch.testing.assert_close(sample[F.DEPTH_KEY], original[F.DEPTH_KEY])
        torch.testing.assert_close(sample[F.WRENCH_WINDOW_KEY], original[F.WRENCH_WINDOW_KEY])
        stiffness.append(float(sample["action"][F.ACP_ACTION_SLICES["stiffness"]]))
    # The episode starts in free air and ends pressing ~12 N into the surface.
    assert stiffness[0] == pytest.approx(3000.0) and min(stiffness) < 1000.0
    stats = labelled.meta.stats["action"]
    assert np.asarray(stats["min"]).shape == (21,)
    assert float(np.asarray(stats["max"])[18]) == pytest.approx(3000.0)


def test_missing_state_names_the_command(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = tmp_path / "bad"
    bad = LeRobotDataset.create(
        "local/bad", fps=10, root=root, use_videos=False,
        features={"observation.joints": {"dtype": "float32", "shape": (3,), "names": ["a", "b", "c"]},
                  "action": {"dtype": "float32", "shape": (3,), "names": ["a", "b", "c"]}},
    )
    for _ in range(3):
        bad.add_frame({"observation.joints": np.zeros(3, np.float32), "action": np.zeros(3, np.float32), "task": "x"})
    bad.save_episode()
    bad.finalize()
    with pytest.raises(MissingFeaturesError, match=r"observation\.state.*umift convert"):
        label_dataset("local/bad", root, "local/out", tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_a_dataset_labelled_already_or_a_root_without_a_dataset_is_refused_by_the_command(raw_dataset, tmp_path, capsys):
    from lerobot_umift.cli import main

    def label(root, output):
        return main(["label", "local/raw", "--root", str(root), "--output-repo-id", "local/x", "--output-root", str(output)])

    assert label(raw_dataset, tmp_path / "labelled") == 0
    capsys.readouterr()
    assert label(tmp_path / "labelled", tmp_path / "twice") == 2
    assert "is already labelled" in capsys.readouterr().err and not (tmp_path / "twice").exists()
    missing = tmp_path / "not_recorded"
    assert label(missing, tmp_path / "out") == 2
    assert "no LeRobot dataset at --root" in capsys.readouterr().err
    assert not missing.exists()  # LeRobot's lookup created it, and then sim-record refused the folder
    assert main(["label", "local/raw", "--root", str(raw_dataset), "--output-repo-id", "local/x", "--output-root",
                 str(tmp_path / "out"), "--k-min", "3000", "--k-max", "200"]) == 2
    assert "--k-min (3000.0) must not exceed --k-max (200.0)" in capsys.readouterr().err


def test_existing_output_root_is_refused(raw_dataset, tmp_path):
    with pytest.raises(FileExistsError, match="--output-root"):
        label_dataset("local/raw", raw_dataset, "local/lab", tmp_path)


def test_raw_lerobot_record_layout_is_restored_to_the_contract(raw_dataset, tmp_path):
    """A raw recording (block flattened into observation.state) labels to the same dataset as the contract layout."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    write_dataset(tmp_path / "flat", repo_id="local/flat", n_episodes=2, n_frames=20, raw_layout=True)
    flat = LeRobotDataset("local/flat", root=tmp_path / "flat")
    assert flat.meta.features["observation.state"]["shape"][0] == F.STATE_DIM + F.wrench_block_rows(10) * 13
    assert F.WRENCH_WINDOW_KEY not in flat.meta.features
    restored = label_dataset("local/flat", tmp_path / "flat", "local/restored", tmp_path / "restored", keep_wrench_block=True)
    reference = label_dataset("local/raw", raw_dataset, "local/ref", tmp_path / "ref", keep_wrench_block=True)
    assert restored.meta.features["observation.state"]["names"] == list(F.STATE_NAMES)
    for key in ("action", F.POSITION_ACTION_KEY, "observation.state", F.WRENCH_WINDOW_KEY, F.WRENCH_BLOCK_KEY):
        assert tuple(restored.meta.features[key]["shape"]) == tuple(reference.meta.features[key]["shape"]), key
    for index in (0, 9, 27):
        a, b = restored[index], reference[index]
        for key in ("action", "observation.state", F.WRENCH_WINDOW_KEY):
            torch.testing.assert_close(a[key], b[key], atol=1e-6, rtol=1e-6)
        torch.testing.assert_close(a[F.WRENCH_BLOCK_KEY], b[F.WRENCH_BLOCK_KEY], equal_nan=True)
    window_stats = restored.meta.stats[F.WRENCH_WINDOW_KEY]
    assert np.asarray(window_stats["mean"]).shape == (12,) and np.all(np.isfinite(window_stats["std"]))


def test_dataset_without_wrench_block_falls_back_to_per_frame_wrenches(tmp_path):
    write_dataset(tmp_path / "noforce", repo_id="local/noforce", n_episodes=1, n_frames=6, with_wrench_block=False)
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset("local/noforce", root=tmp_path / "noforce")
    assert F.WRENCH_BLOCK_KEY not in ds.meta.features
    # The per-frame fallback still labels it (the window is there).
    out = label_dataset("local/noforce", tmp_path / "noforce", "local/noforce_lab", tmp_path / "lab")
    assert out.meta.features["action"]["shape"] == (F.ACP_ACTION_DIM,)


def test_a_converted_session_labels_to_the_contract_layout(tmp_path):
    """umift convert (the lerobot-record layout) -> umift label -> the policy's features."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_umift.data.converter import ConvertConfig, convert
    from lerobot_umift.recording.session import write_session
    from lerobot_umift.recording.synthetic import synthetic_session

    write_session(tmp_path / "sessions" / "s0", synthetic_session(duration_s=1.5, seed=0, start_s=1000.0))
    convert([tmp_path / "sessions"], ConvertConfig(repo_id="local/conv", root=str(tmp_path / "conv"), image_height=24, image_width=32), progress=False)
    converted = LeRobotDataset("local/conv", root=tmp_path / "conv")
    rows = F.block_rows_from_names(converted.meta.features["observation.state"]["names"])
    labelled = label_dataset("local/conv", tmp_path / "conv", "local/conv_lab", tmp_path / "lab")
    assert labelled.meta.features["observation.state"]["shape"] == (F.STATE_DIM,)
    assert F.WRENCH_BLOCK_KEY not in labelled.meta.features  # the converted source keeps it
    assert labelled.meta.features[F.WRENCH_WINDOW_KEY]["shape"] == (F.WRENCH_WINDOW_LENGTH, 12)
    last = len(labelled) - 1
    sample, raw = labelled[last], converted[last]
    state, block = F.split_raw_state(raw["observation.state"].numpy(), rows)
    np.testing.assert_allclose(sample["observation.state"].numpy(), state, atol=1e-6)
    # The window's newest row is the newest sample of the frame's block.
    newest = block[np.flatnonzero(~np.isnan(block[:, 0]))[-1], 1:]
    np.testing.assert_allclose(sample[F.WRENCH_WINDOW_KEY][-1].numpy(), newest, atol=1e-6)
    action = sample["action"].numpy()
    assert 200.0 <= action[18] <= 3000.0
    np.testing.assert_allclose(action[:9], state[:9], atol=1e-6)  # reference = the recorded pose


def test_keep_wrench_block_copies_the_full_rate_record(raw_dataset, tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_umift.cli import main

    out_root = tmp_path / "kept"
    argv = ["label", "local/raw", "--root", str(raw_dataset), "--output-repo-id", "local/kept", "--output-root", str(out_root)]
    assert main([*argv, "--keep-wrench-block"]) == 0
    source = LeRobotDataset("local/raw", root=raw_dataset)
    kept = LeRobotDataset("local/kept", root=out_root)
    assert kept.meta.features[F.WRENCH_BLOCK_KEY]["shape"] == source.meta.features[F.WRENCH_BLOCK_KEY]["shape"]
    for index in (0, 27):
        torch.testing.assert_close(kept[index][F.WRENCH_BLOCK_KEY], source[index][F.WRENCH_BLOCK_KEY], equal_nan=True)


def test_a_late_frame_keeps_the_force_stream_in_recorded_order():
    """lerobot-record stamps frames frame_index / fps; a block's dt_s is relative to the real (late) capture."""
    from lerobot_umift.labels.dataset import SourceTable, _stream, policy_windows
    from lerobot_umift.recording.alignment import index_at_or_before, unblock
    from lerobot_umift.recording.assembler import AssemblerConfig, FrameAssembler

    assembler = FrameAssembler(AssemblerConfig(fps=10.0))
    t0 = 1000.0
    times = t0 + np.arange(0, 3, 1 / 360)
    assembler.streams["wrench"].extend(times, np.repeat(np.arange(len(times), dtype=np.float32)[:, None], 12, axis=1))
    phone = t0 + np.arange(0, 3, 1 / 60)
    assembler.streams["rgb"].extend(phone, [np.zeros((4, 4, 3), np.uint8)] * len(phone))
    assembler.streams["depth"].extend(phone, [np.zeros((4, 4), np.float32)] * len(phone))
    assembler.streams["pose"].extend(phone, [np.eye(4)] * len(phone))
    assembler.streams["width"].extend(phone, [0.05] * len(phone))
    captures = t0 + 0.5 + np.array([0.0, 0.1, 0.2, 0.35, 0.45, 0.55, 0.65])  # the fourth tick is 50 ms late
    frames = [assembler.assemble(float(t)) for t in captures]
    blocks = np.stack([f.wrench_block for f in frames]).astype(float)
    state = np.stack([f.state for f in frames]).astype(float)
    stamps = np.arange(len(frames)) / 10.0  # lerobot-record's timestamp
    table = SourceTable(state=state, block=blocks, episode=np.zeros(len(frames), int), frame=np.arange(len(frames)),
                        timestamp=stamps, raw_layout=True)
    sample_times, values = _stream(table, np.arange(len(frames)))
    recorded = np.concatenate([b[~np.isnan(b[:, 0]), 1] for b in blocks])
    assert np.array_equal(values[:, 0], recorded) and np.all(np.diff(recorded) == 1)  # recorded order, no gap
    assert np.all(np.diff(sample_times) > 0)
    for k, frame in enumerate(frames):
        # Each frame's newest sample is the latest at or before its timestamp (what the labels and windows read).
        newest = frame.wrench_block[~np.isnan(frame.wrench_block[:, 0])][-1, 1]
        assert values[index_at_or_before(sample_times, stamps[k]), 0] == newest
        if k:
            assert sample_times[values[:, 0] == frame.wrench_block[0, 1]][0] > stamps[k - 1]
    # On-time frames keep frame time + dt_s; only the late one is fitted into its period.
    on_time = np.concatenate([stamps[k] + b[~np.isnan(b[:, 0]), 0] for k, b in enumerate(blocks) if k != 3])
    assert np.allclose(np.delete(sample_times, np.flatnonzero(np.isin(values[:, 0], blocks[3, :, 1]))), on_time)
    assert np.array_equal(unblock(blocks, stamps)[0], sample_times)  # plot-episode reads the same stream
    windows = policy_windows(table)
    assert np.array_equal(windows[:, -1, 0], state[:, 10])  # the window ends at the frame's own newest sample
