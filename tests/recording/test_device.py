"""The shared handheld device: one set of settings, lost force samples said, phone clock offsets named."""

from __future__ import annotations

import logging
import time

import pytest

from lerobot_umift.recording.assembler import StreamDropout
from lerobot_umift.recording.device import HandheldDevice, HandheldSourceSettings, PhoneClockError, check_phone_clock
from lerobot_umift.recording.session import write_session
from lerobot_umift.recording.synthetic import synthetic_session

@pytest.fixture(scope="module")
def session_dir(tmp_path_factory):
    return write_session(tmp_path_factory.mktemp("device") / "session", synthetic_session(duration_s=6.0))


def test_robot_and_teleop_with_different_device_flags_are_refused(session_dir):
    from lerobot_robot_umift import UmiFtHandheld, UmiFtHandheldConfig, UmiFtHandheldTeleop, UmiFtHandheldTeleopConfig

    teleop = UmiFtHandheldTeleop(UmiFtHandheldTeleopConfig(session=str(session_dir)))
    robot = UmiFtHandheld(UmiFtHandheldConfig(session=str(session_dir), wrench_stale_after_s=1.0))
    teleop.connect()  # lerobot-record connects the teleoperator first
    try:
        with pytest.raises(ValueError) as refused:
            robot.connect()
        message = str(refused.value)
        assert "--teleop.wrench_stale_after_s=0.1 vs --robot.wrench_stale_after_s=1.0" in message
        assert "Give --teleop.* the same values as --robot.*" in message
        assert "session" not in message.split("differ:")[1].split(".")[0]  # only the fields that differ
        # The same flags join the one device.
        same = UmiFtHandheld(UmiFtHandheldConfig(session=str(session_dir)))
        same.connect()
        assert same._device is teleop._device
        same.disconnect()
    finally:
        teleop.disconnect()
    robot.connect()  # nothing held any more: its own settings are fine
    robot.disconnect()


def test_force_samples_that_fall_in_no_frame_are_warned(session_dir, caplog):
    device = HandheldDevice(HandheldSourceSettings(session=str(session_dir), image_height=24, image_width=32))
    device.connect()
    try:
        with caplog.at_level(logging.WARNING, logger="lerobot_umift.recording.device"):
            device.capture()
            time.sleep(0.26)  # more than the block's two periods at 10 fps
            late = device.capture()
            time.sleep(0.45)  # more than three periods: the block restarts
            paused = device.capture()
    finally:
        device.disconnect()
    lost = late.block_overflow + late.skipped_samples
    assert lost > 0 and paused.skipped_samples > 0
    warned = [r.getMessage() for r in caplog.records]
    assert any(f"{lost} CoinFT samples" in m and ("record loop" in m) for m in warned), warned
    assert any(f"{paused.skipped_samples} CoinFT samples fall in no frame" in m for m in warned), warned


def test_phone_clock_check_names_the_offset_flag():
    settings = HandheldSourceSettings(source="live", coinft_port="/dev/null", phone_clock_offset_s=0.2)
    check_phone_clock("rgb", 100.0, 100.3, settings)  # latency, not an offset
    with pytest.raises(PhoneClockError, match=r"ahead of.*--robot.phone_clock_offset_s=-0.800 and --teleop.phone_clock_offset_s=-0.800"):
        check_phone_clock("pose", 101.0, 100.0, settings)


SESSION_START_S = 1_000.0
GAP_S = (1.0, 3.5)  # no phone image in this stretch of the session (seconds after its start)


@pytest.fixture(scope="module")
def session_with_a_phone_gap(tmp_path_factory):
    """Six seconds in which the phone sends no image from 1.0 to 3.5 s while the fingers stream on."""
    session = synthetic_session(duration_s=6.0, start_s=SESSION_START_S)
    offset_s = session.rgb_times_s - SESSION_START_S
    kept = (offset_s < GAP_S[0]) | (offset_s > GAP_S[1])
    session.rgb_times_s, session.rgb = session.rgb_times_s[kept], session.rgb[kept]
    return write_session(tmp_path_factory.mktemp("phone_gap") / "session", session)


def capture_in_the_gap(session_dir, **settings):
    """A frame 0.7 s or more into the gap (the replay clock is the session's; a loaded machine may capture later,
    still inside the 2.5 s gap)."""
    device = HandheldDevice(HandheldSourceSettings(session=str(session_dir), image_height=24, image_width=32, **settings))
    device.connect()
    try:
        while device.now() - SESSION_START_S < GAP_S[0] + 0.7:
            time.sleep(0.01)
        frame = device.capture()
        assert device.now() - SESSION_START_S < GAP_S[1], "captured after the gap: the machine stalled for seconds"
        return frame
    finally:
        device.disconnect()


def test_a_silent_phone_stream_names_the_flag_that_raises_its_limit(session_with_a_phone_gap):
    with pytest.raises(StreamDropout) as dropout:
        capture_in_the_gap(session_with_a_phone_gap)
    assert dropout.value.stream == "rgb"
    message = str(dropout.value)
    assert "the rgb stream has been silent for" in message and "(limit 0.5 s)" in message
    assert "--robot.phone_stale_after_s" in message
    # The same gap within a raised limit is a frame.
    frame = capture_in_the_gap(session_with_a_phone_gap, phone_stale_after_s=GAP_S[1] - GAP_S[0] + 0.5)
    assert frame.rgb.shape == (24, 32, 3)


def test_a_phone_stale_limit_must_be_positive(session_dir):
    with pytest.raises(ValueError, match="phone_stale_after_s must be positive"):
        HandheldSourceSettings(session=str(session_dir), phone_stale_after_s=0.0)
