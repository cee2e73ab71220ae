"""The per-finger CSV: an earlier recording is never written over; torn and broken rows."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from lerobot_umift.sensors.coinft.errors import CoinFTError
from lerobot_umift.sensors.coinft.recording import FingerCsvWriter, read_finger_csv, refuse_earlier_recording


def _write(path, n=5, start=1_797_855_370.0):
    writer = FingerCsvWriter(path)
    wrench = np.arange(n * 6, dtype=float).reshape(n, 6)
    counts = np.arange(n * 12, dtype=float).reshape(n, 12)
    writer.write(start + 0.003 * np.arange(n), wrench, counts)
    writer.close()
    return wrench, counts


def test_a_second_writer_refuses_the_file_and_leaves_its_rows(tmp_path):
    path = tmp_path / "coinft_left.csv"
    wrench, _ = _write(path)
    with pytest.raises(CoinFTError, match="already exists: record into a new folder"):
        FingerCsvWriter(path)
    np.testing.assert_array_equal(read_finger_csv(path)["wrench"], wrench)
    FingerCsvWriter(path, overwrite=True).close()  # asked for: the file is started again
    assert len(read_finger_csv(path)["timestamp"]) == 0


def test_an_earlier_recording_folder_is_named_in_the_refusal(tmp_path):
    refuse_earlier_recording(tmp_path / "new")  # an absent or empty folder is fine
    _write(tmp_path / "coinft_right.csv")
    with pytest.raises(CoinFTError, match=r"already holds a recording \(coinft_right.csv\)"):
        refuse_earlier_recording(tmp_path)


def test_a_torn_last_row_is_left_out_with_a_warning(tmp_path, caplog):
    path = tmp_path / "coinft_left.csv"
    wrench, counts = _write(path)
    with path.open("a") as handle:
        handle.write("1797855371.000000,0.5,0.25,1")  # the recorder stopped mid-row
    with caplog.at_level(logging.WARNING):
        data = read_finger_csv(path)
    np.testing.assert_array_equal(data["wrench"], wrench)
    np.testing.assert_array_equal(data["counts"], counts)
    assert "line 7: torn last row left out" in caplog.text


def test_a_broken_row_inside_the_file_names_its_line(tmp_path):
    path = tmp_path / "coinft_left.csv"
    _write(path)
    lines = path.read_text().splitlines()
    lines[3] = lines[3].replace(",", ",x", 1)  # a corrupted cell in the third sample
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(CoinFTError, match=r"coinft_left.csv line 4 is not a row of 19 numbers .*repair or delete that line"):
        read_finger_csv(path)
