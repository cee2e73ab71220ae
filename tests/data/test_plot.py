"""umift plot-episode on a converted dataset: the PNG is written at the documented size; bad indices are one clear line."""

from __future__ import annotations

import numpy as np
import pytest

from lerobot_umift.cli import main as umift
from lerobot_umift.data.converter import ConvertConfig, convert
from lerobot_umift.data.plot import FIGURE_DPI, FIGURE_SIZE_IN, episode_series
from lerobot_umift.recording.session import write_session
from lerobot_umift.recording.synthetic import synthetic_session

from .conftest import load_dataset


@pytest.fixture()
def dataset_root(tmp_path, hf_home):
    for i in range(2):
        write_session(tmp_path / "src" / f"s{i}", synthetic_session(duration_s=1.2, seed=i))
    root = tmp_path / "ds"
    convert([tmp_path / "src"], ConvertConfig(repo_id="local/ds", root=str(root), image_height=48, image_width=64), progress=False)
    return root


def test_plot_episode_writes_a_png_of_the_expected_size(dataset_root, tmp_path, capsys):
    import matplotlib.image

    output = tmp_path / "plots" / "episode_1.png"
    assert umift(["plot-episode", str(dataset_root), "1", "--output", str(output)]) == 0
    assert f"wrote {output}" in capsys.readouterr().out
    image = matplotlib.image.imread(output)
    assert image.shape[:2] == (int(FIGURE_SIZE_IN[1] * FIGURE_DPI), int(FIGURE_SIZE_IN[0] * FIGURE_DPI))
    assert image[..., :3].std() > 0.05  # not a blank canvas


def test_the_plot_uses_every_force_sample(dataset_root):
    series = episode_series(load_dataset("local/ds", dataset_root), 0)
    frames = len(series["frame_times_s"])
    assert len(series["wrench_times_s"]) == 36 * frames
    assert np.all(np.diff(series["wrench_times_s"]) > 0)


def test_a_bad_episode_index_is_one_clear_line(dataset_root, tmp_path, capsys):
    assert umift(["plot-episode", str(dataset_root), "7", "--output", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == "umift plot-episode: episode 7 does not exist: the dataset has 2 episode(s), numbered 0..1"
    assert not (tmp_path / "x.png").exists()
    assert umift(["plot-episode", str(tmp_path), "0", "--output", str(tmp_path / "y.png")]) == 2
    assert "not a LeRobotDataset" in capsys.readouterr().err


def test_a_labelled_dataset_points_to_its_source_for_the_full_rate_plot(dataset_root, tmp_path, capsys):
    from lerobot_umift.labels.dataset import label_dataset

    label_dataset("local/ds", dataset_root, "local/lab", tmp_path / "lab")
    assert umift(["plot-episode", str(tmp_path / "lab"), "0", "--output", str(tmp_path / "lab.png")]) == 2
    assert "plot the dataset it was labelled from, or label again with --keep-wrench-block" in capsys.readouterr().err
    label_dataset("local/ds", dataset_root, "local/kept", tmp_path / "kept", keep_wrench_block=True)
    kept, source = (episode_series(load_dataset(name, root), 1) for name, root in (("local/kept", tmp_path / "kept"), ("local/ds", dataset_root)))
    np.testing.assert_allclose(kept["wrench_left"], source["wrench_left"], atol=1e-6)
    np.testing.assert_allclose(kept["wrench_times_s"], source["wrench_times_s"], atol=1e-9)
