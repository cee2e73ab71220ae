"""Raw session files: written, read back, and broken ones explained."""

from __future__ import annotations

import time

import numpy as np
import pytest

from lerobot_umift.recording.assembler import FrameAssembler, StreamDropout
from lerobot_umift.recording.replay import ReplaySource
from lerobot_umift.recording.session import SessionError, read_session, write_session
from lerobot_umift.recording.synthetic import synthetic_session


def test_session_round_trip_with_clock_offset(tmp_path):
    session = synthetic_session(duration_s=1.0, phone_clock_offset_s=0.25)
    write_session(tmp_path / "s", session)
    loaded = read_session(tmp_path / "s")
    assert np.allclose(loaded.wrench_left, session.wrench_left, atol=1e-4)
    assert np.allclose(loaded.wrench_times_s, session.wrench_times_s, atol=1e-6)
    assert np.allclose(loaded.pose_times_s, session.pose_times_s)  # phone clock converted back
    # On disk the phone's stamps are its own clock: laptop = phone + offset, so phone = laptop - 0.25 s.
    import json

    on_disk = json.loads((tmp_path / "s" / "phone" / "poses.json").read_text())["poseTimes"]
    assert np.allclose(on_disk, session.pose_times_s - 0.25)
    rgb_on_disk = json.loads((tmp_path / "s" / "phone" / "rgb_times.json").read_text())["times"]
    assert np.allclose(rgb_on_disk, session.rgb_times_s - 0.25)
    assert np.allclose(loaded.rgb_times_s, session.rgb_times_s)
    assert np.allclose(loaded.world_T_camera, session.world_T_camera)
    assert loaded.rgb.shape == session.rgb.shape
    assert np.abs(loaded.rgb.astype(int) - session.rgb).mean() < 8  # mp4 is lossy
    assert np.allclose(loaded.depth_m, session.depth_m)
    assert np.allclose(loaded.width_m, session.width_m)


@pytest.mark.parametrize("missing", ["coinft_right.csv", "phone/poses.json", "phone/rgb.mp4", "session.json"])
def test_missing_stream_is_named(tmp_path, missing):
    write_session(tmp_path / "s", synthetic_session(duration_s=0.5))
    (tmp_path / "s" / missing).unlink()
    with pytest.raises(SessionError, match=missing.split("/")[-1]):
        read_session(tmp_path / "s")


def test_finger_files_from_different_recordings_are_refused(tmp_path):
    """Both CSVs hold one Teensy frame per row; epoch stamps 1 ms apart are another recording, not rounding."""
    write_session(tmp_path / "s", synthetic_session(duration_s=0.5, start_s=1_797_855_370.0))
    right = tmp_path / "s" / "coinft_right.csv"
    lines = right.read_text().splitlines()
    stamp = lines[5].split(",", 1)
    lines[5] = f"{float(stamp[0]) + 0.001:.6f},{stamp[1]}"
    right.write_text("\n".join(lines) + "\n")
    with pytest.raises(SessionError, match="must hold the same timestamps"):
        read_session(tmp_path / "s")


def test_a_broken_finger_csv_is_a_session_error_naming_the_line(tmp_path):
    write_session(tmp_path / "s", synthetic_session(duration_s=0.5))
    left = tmp_path / "s" / "coinft_left.csv"
    lines = left.read_text().splitlines()
    lines[2] = "not,a,row"
    left.write_text("\n".join(lines) + "\n")
    with pytest.raises(SessionError, match="coinft_left.csv line 3"):
        read_session(tmp_path / "s")


def test_a_stream_with_more_samples_than_stamps_is_refused(tmp_path):
    session = synthetic_session(duration_s=0.5)
    write_session(tmp_path / "s", session)
    poses = tmp_path / "s" / "phone" / "poses.json"
    import json

    table = json.loads(poses.read_text())
    table["poseTimes"] = table["poseTimes"][:-3]
    poses.write_text(json.dumps(table))
    with pytest.raises(SessionError, match="pose stream has .* samples but .* time stamps"):
        read_session(tmp_path / "s")


def test_stamps_out_of_recording_order_are_refused():
    session = synthetic_session(duration_s=0.5)
    times = session.depth_times_s.copy()
    times[[3, 4]] = times[[4, 3]]
    with pytest.raises(SessionError, match="depth time stamps go back in time after sample 3"):
        type(session)(**{**session.__dict__, "depth_times_s": times})


def test_replay_faster_than_real_time_delivers_every_sample(tmp_path):
    session = synthetic_session(duration_s=1.0)
    assembler = FrameAssembler()
    source = ReplaySource(session, assembler, speed=4.0, loop=False)
    source.start()
    deadline = time.monotonic() + 5
    while source.running and time.monotonic() < deadline:
        time.sleep(0.01)
    source.stop()
    assert source.pushed["wrench"] == len(session.wrench_times_s)
    assert source.pushed["rgb"] == len(session.rgb_times_s)
    assert assembler.streams["wrench"].received == len(session.wrench_times_s)


def test_a_frame_catches_the_replay_up_when_its_feeder_thread_lags(tmp_path):
    """A loaded CPU can keep the feeder from running for longer than the 0.1 s wrench limit; the recorded
    samples exist already, so catch_up() delivers them and the frame is not a dropout."""
    session = synthetic_session(duration_s=2.0)
    assembler = FrameAssembler()
    source = ReplaySource(session, assembler, loop=False, poll_s=30.0)  # one push at start, then nothing for 30 s
    source.start()
    try:
        time.sleep(0.35)
        clock_s = source.now()
        source.catch_up(clock_s - 0.2)  # where a feeder 0.2 s late would have left the streams
        with pytest.raises(StreamDropout, match="wrench stream has been silent"):
            assembler.assemble(clock_s)
        source.catch_up(clock_s)
        frame = assembler.assemble(clock_s)
    finally:
        source.stop()
    assert not source.running  # the feeder waits on the stop flag, not out its 30 s poll
    due = session.wrench_times_s <= clock_s
    assert source.pushed["wrench"] == due.sum()
    assert assembler.streams["wrench"].last_time_s == session.wrench_times_s[due][-1]
    assert frame.time_s == clock_s


def test_a_session_recorded_without_calibration_is_refused_with_the_command(tmp_path):
    """`umift coinft record` without calibrations leaves the wrench cells empty: they would convert into NaN forces."""
    session = synthetic_session(duration_s=0.5)
    session.wrench_left[:] = np.nan
    write_session(tmp_path / "s", session)
    with pytest.raises(SessionError, match=r"coinft_left.csv has \d+ of \d+ rows without a wrench.*umift coinft record --left-calibration .* --right-calibration"):
        read_session(tmp_path / "s")
