"""`umift sim-record`: expert demonstrations written with the live recorder's features, every force sample kept."""

from __future__ import annotations

import numpy as np
import pytest

from lerobot_umift.cli import main as umift
from lerobot_umift.data.dataset_features import handheld_dataset_features
from lerobot_umift.data.sim_record import DEFAULT_TAIL_STEPS
from lerobot_umift.features import block_rows_from_names, split_raw_state


def test_sim_record_writes_handheld_format_demonstrations(tmp_path, hf_home, capsys):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = tmp_path / "wipe_sim"
    assert umift(["sim-record", "--episodes", "2", "--repo-id", "local/wipe_sim", "--root", str(root), "--image-size", "32"]) == 0
    out = capsys.readouterr().out
    assert "episodes: 2 saved" in out and "0 dropped" in out

    dataset = LeRobotDataset("local/wipe_sim", root=root)
    assert dataset.num_episodes == 2
    expected = handheld_dataset_features(10, 32, 32)
    assert {k: tuple(v["shape"]) for k, v in expected.items()} == {
        k: tuple(v["shape"]) for k, v in dataset.features.items() if k in expected
    }
    names = dataset.features["observation.state"]["names"]
    rows = block_rows_from_names(names)
    episode = np.array(dataset.hf_dataset["episode_index"])
    states = np.stack([np.asarray(s) for s in dataset.hf_dataset["observation.state"]])
    for e in range(2):
        state, blocks = split_raw_state(states[episode == e], rows)
        valid = ~np.isnan(blocks[..., 0])
        per_frame = valid.sum(axis=1)
        # 360 Hz at 10 fps: 36 samples a frame (35..37 with the tick grid), none lost in between.
        assert per_frame[1:].min() >= 34 and per_frame.max() <= 38
        # A demonstration presses: the fingers feel real force at some point, and the width changes (grasp).
        assert np.abs(state[:, 10:22]).max() > 5.0
        assert state[:, 9].max() - state[:, 9].min() > 0.01


def test_episodes_are_split_over_scenes_in_even_blocks():
    import pytest

    from lerobot_umift.data.sim_record import episode_scenes
    from lerobot_umift.sim.scenes_wild import TRAINING_SCENES, UnknownSceneError

    assert episode_scenes(None, 3) == [None, None, None]
    assert episode_scenes("wild_test", 2) == ["wild_test", "wild_test"]
    assert episode_scenes(["lab", "wild_03"], 5) == ["lab", "lab", "lab", "wild_03", "wild_03"]
    wild = episode_scenes("wild", 30)
    assert [wild.count(name) for name in TRAINING_SCENES] == [2] * 15
    assert wild == sorted(wild)  # consecutive blocks: one env at a time
    assert "wild_test" not in episode_scenes("wild", 40)  # the held-out scene is never recorded by 'wild'
    with pytest.raises(UnknownSceneError, match="comma-separated"):
        episode_scenes(["lab", "garden"], 4)


def test_sim_record_over_several_scenes(tmp_path, hf_home, capsys):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = tmp_path / "bulb_wild"
    args = ["sim-record", "--task", "BulbInsertion-v0", "--episodes", "2", "--scene", "wild_00,wild_01"]
    assert umift([*args, "--repo-id", "local/bulb_wild", "--root", str(root), "--image-size", "32"]) == 0
    assert "episodes: 2 saved" in capsys.readouterr().out
    assert LeRobotDataset("local/bulb_wild", root=root).num_episodes == 2


def test_an_expert_that_keeps_failing_stops_with_the_fix_named(tmp_path, hf_home, capsys, caplog):
    """50 mm of execution noise makes the bulb expert drop the bulb: the command says which flag to lower."""
    import json

    root = tmp_path / "bulb_noisy"
    rc = umift(
        ["sim-record", "--task", "BulbInsertion-v0", "--episodes", "2", "--execution-noise-mm", "50", "--max-failed-seeds",
         "1", "--repo-id", "local/bulb_noisy", "--root", str(root), "--image-size", "32"]
    )
    err = capsys.readouterr().err
    assert rc == 1
    assert "failed 1 seed(s) in a row (0: " in err and "lower --execution-noise-mm" in err and str(root) in err
    assert json.loads((root / "meta" / "info.json").read_text())["total_episodes"] == 0  # finalised, not left half-written
    assert "Episodes: 0; frames: 0" in (root / "README.md").read_text()  # and its card says what it holds
    assert "trying the next seed" not in caplog.text  # the only seed it may try was its last


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--episodes", "0"], "--episodes must be at least 1, got 0"),
        (["--seed", "-1"], "--seed must be at least 0, got -1"),
        (["--image-size", "0"], "--image-size must be at least 1, got 0"),
        (["--max-failed-seeds", "0"], "--max-failed-seeds must be at least 1, got 0"),
        (["--scenario", "fork"], "unknown scenario 'fork' for WhiteboardWipe-v0"),
        (["--scene", "garden"], "unknown scene(s) ['garden']"),
    ],
)
def test_a_bad_argument_is_one_line_naming_the_flag_and_writes_nothing(tmp_path, capsys, flags, message):
    root = tmp_path / "x"
    assert umift(["sim-record", *flags, "--repo-id", "local/x", "--root", str(root)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("umift sim-record: ") and message in err and "Traceback" not in err
    assert not root.exists()


def test_expert_settings_reach_the_expert_and_a_wrong_name_records_nothing(tmp_path, hf_home, capsys):
    """``--expert-setting align_first=true`` slows the bulb's sideways approach: the episode is longer than the default's.

    Each dataset card records the settings and the tail steps it was recorded with.
    """
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    lengths = {}
    for name, settings in (("direct", ["--tail-steps", "7"]), ("align", ["--expert-setting", "align_first=true"])):
        root = tmp_path / name
        args = ["sim-record", "--task", "BulbInsertion-v0", "--episodes", "1", "--seed", "3", *settings]
        assert umift([*args, "--repo-id", f"local/{name}", "--root", str(root), "--image-size", "32"]) == 0
        lengths[name] = LeRobotDataset(f"local/{name}", root=root).num_frames
    assert lengths["align"] > lengths["direct"] + 5
    card = (tmp_path / "align" / "README.md").read_text()
    assert "recorded with `umift sim-record`" in card and "first seed 3" in card and "`align_first=true`" in card
    assert f"{DEFAULT_TAIL_STEPS} tail steps after the first success" in card
    direct_card = (tmp_path / "direct" / "README.md").read_text()
    assert "expert settings none (the defaults)" in direct_card and "7 tail steps after the first success" in direct_card

    root = tmp_path / "typo"
    rc = umift(["sim-record", "--task", "BulbInsertion-v0", "--expert-setting", "align_frist=true",
                "--repo-id", "local/typo", "--root", str(root)])
    assert rc == 2
    assert "has no setting align_frist; its settings are:" in capsys.readouterr().err
    assert not root.exists()


def test_an_existing_root_is_one_line_and_left_as_it_was(tmp_path, capsys):
    root = tmp_path / "kept"
    root.mkdir()
    (root / "mine.txt").write_text("kept")
    assert umift(["sim-record", "--repo-id", "local/x", "--root", str(root)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("umift sim-record: ") and "already exists: choose a new folder" in err and "Traceback" not in err
    assert [p.name for p in root.iterdir()] == ["mine.txt"]
