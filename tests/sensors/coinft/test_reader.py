"""The reader against an emulated CoinFT on a pseudo-terminal: real bytes at 360 Hz, real faults."""

from __future__ import annotations

import time

import numpy as np
import pytest

from lerobot_umift.sensors.coinft.errors import CoinFTDisconnectedError, CoinFTNoFramesError, CoinFTPortError
from lerobot_umift.sensors.coinft.framing import Framing
from lerobot_umift.sensors.coinft.processing import causal_moving_average, tare_offsets
from lerobot_umift.sensors.coinft.reader import CoinFTReader, CoinFTReaderConfig

from .conftest import random_calibration, wait_until


def _reader(port: str, **overrides) -> CoinFTReader:
    fields = {"tare_samples": 0} | overrides
    return CoinFTReader(CoinFTReaderConfig(port=port, **fields))


def _assert_subsequence(received: np.ndarray, sent: list[np.ndarray]) -> int:
    """Every received sample is a sent intact frame, in order (nothing corrupt or reordered); returns how many sent frames that spans."""
    keys = [frame.tobytes() for frame in sent]
    position = 0
    for sample in received:
        key = sample.tobytes()
        while position < len(keys) and keys[position] != key:
            position += 1
        assert position < len(keys), "a received sample matches no intact frame that was sent (corrupt or out of order)"
        position += 1
    return position


def test_streams_only_after_start_and_at_the_device_rate(make_device):
    device = make_device()
    time.sleep(0.1)
    assert device.frames_attempted == 0 and device.commands == []  # silent until told 's'
    reader = _reader(device.port).start()
    try:
        assert reader.wait_for_samples(180, timeout_s=3.0)
        assert device.commands == ["i", "s"]  # idled and flushed first: the stream starts at a frame boundary
        samples = reader.read_new()
        sent = device.intact_frames()
        np.testing.assert_array_equal(samples.raw_counts, np.stack(sent[: len(samples)]))  # lossless, in order
        assert np.all(np.diff(samples.seq) == 1)
        assert np.all(np.diff(samples.t_monotonic_s) > 0)
        span = samples.t_monotonic_s[-1] - samples.t_monotonic_s[0]
        assert 300 < (len(samples) - 1) / span < 420  # ~360 Hz on host stamps
        assert abs(samples.t_wall_s[-1] - time.time()) < 0.2
        assert np.all(np.isnan(samples.wrench))  # no calibration: wrenches are NaN, never made up
    finally:
        reader.stop()
    wait_until(lambda: not device.streaming, 1.0)
    assert device.commands == ["i", "s", "i"]


def test_garbage_and_torn_frames_never_yield_a_corrupt_sample(make_device):
    device = make_device(garbage_every=15, torn_every=23, seed=4)
    with _reader(device.port) as reader:
        assert reader.wait_for_samples(200, timeout_s=3.0)
        samples = reader.read_new()
        stats = reader.stats()
    spanned = _assert_subsequence(samples.raw_counts, device.intact_frames())
    # A garbage burst or a torn frame costs only the intact frame before it (its end is unproven).
    bursts, tears = device.frames_attempted // 15, device.frames_attempted // 23
    assert spanned - len(samples) <= bursts + tears
    assert len(samples) >= 0.75 * spanned
    assert stats.dropped_frames >= device.frames_attempted // 23 > 0
    assert stats.resyncs > 0 and stats.dropped_bytes > 0


def test_hang_up_mid_stream_is_reported_within_half_a_second_and_keeps_samples(make_device):
    device = make_device(hangup_after_frames=120)
    reader = _reader(device.port).start()
    try:
        before = reader.read_new()  # the consumer has read some already
        device.hung_up.wait(timeout=3.0)
        hung_at = time.monotonic()
        wait_until(lambda: reader.error is not None, timeout_s=2.0)
        assert time.monotonic() - hung_at < 0.5
        assert isinstance(reader.error, CoinFTDisconnectedError)
        message = str(reader.error)
        assert device.port in message and "cable" in message and "\n" not in message
        rest = reader.read_new()  # what arrived before the hang-up is still handed out ...
        assert len(before) + len(rest) >= 100
        with pytest.raises(CoinFTDisconnectedError):
            reader.read_new()  # ... then the failure is raised
        assert len(reader.history()) == len(before) + len(rest)
        _assert_subsequence(reader.history().raw_counts, device.intact_frames())
    finally:
        reader.stop()


def test_device_that_never_streams_raises_the_documented_message(make_device):
    device = make_device(answers_start=False)
    reader = _reader(device.port).start()
    started = time.monotonic()
    try:
        wait_until(lambda: reader.error is not None, timeout_s=2.0)
        assert time.monotonic() - started < 0.5
        assert isinstance(reader.error, CoinFTNoFramesError)
        assert str(reader.error) == (
            f"CoinFT on {device.port} sent no frame in 0.4 s: is the sensor powered and streaming ('s' command)?"
        )
        with pytest.raises(CoinFTNoFramesError):
            reader.read_new()
    finally:
        reader.stop()


def test_device_that_falls_silent_is_reported_within_half_a_second(make_device):
    device = make_device(stall_after_frames=100)
    reader = _reader(device.port).start()
    try:
        wait_until(lambda: reader.error is not None, timeout_s=3.0)
        detected = time.monotonic()
        last_frame = reader.history().t_monotonic_s[-1]
        assert detected - last_frame < 0.5
        assert isinstance(reader.error, CoinFTNoFramesError)
        assert len(reader.history()) >= 95  # everything before the stall is kept
    finally:
        reader.stop()


def test_wrong_framing_is_named_in_the_error(make_device):
    device = make_device(framing=Framing.SINGLE)
    reader = _reader(device.port, framing="dual").start()
    try:
        wait_until(lambda: reader.error is not None, timeout_s=2.0)
        assert "no valid 'dual' frame" in str(reader.error) and "--framing" in str(reader.error)
    finally:
        reader.stop()
    # the device is left idle after the failure too, not streaming at a host that has gone
    wait_until(lambda: not device.streaming, 1.0)
    assert device.commands[-1] == "i"


def test_a_device_left_streaming_is_idled_before_the_reader_listens(make_device):
    device = make_device(streaming=True)  # a crashed process never sent 'i'
    time.sleep(0.1)
    assert device.frames_attempted > 0 and device.commands == []
    reader = _reader(device.port).start()
    try:
        assert reader.wait_for_samples(60, timeout_s=3.0)
        assert device.commands == ["i", "s"]
        _assert_subsequence(reader.read_new().raw_counts, device.intact_frames())
    finally:
        reader.stop()


def test_wrong_port_names_the_fix():
    reader = _reader("/dev/does-not-exist-coinft")
    with pytest.raises(CoinFTPortError) as info:
        reader.start()
    message = str(info.value)
    assert message.startswith("cannot open CoinFT port /dev/does-not-exist-coinft: no such device")
    assert "--port" in message and "\n" not in message


def test_permission_and_busy_errors_name_the_fix():
    import errno

    import serial

    denied = CoinFTReader._port_error(
        "/dev/ttyACM0", serial.SerialException(errno.EACCES, "could not open port: Permission denied")
    )
    assert "dialout" in str(denied) and str(denied).startswith("cannot open CoinFT port /dev/ttyACM0: permission denied")
    busy = CoinFTReader._port_error("/dev/ttyACM0", serial.SerialException(errno.EBUSY, "Device or resource busy"))
    assert "close the other program" in str(busy)


def test_unreadable_port_names_the_dialout_fix(tmp_path):
    import os

    if os.geteuid() == 0:
        pytest.skip("root opens any file: the real permission check needs an unprivileged user")
    locked = tmp_path / "ttyLOCKED"
    locked.write_bytes(b"")
    locked.chmod(0)
    with pytest.raises(CoinFTPortError, match="dialout"):
        _reader(str(locked)).start()


def test_reads_never_block_the_caller(make_device):
    device = make_device(answers_start=False)  # connected but silent: the worst case for a blocking read
    reader = _reader(device.port, frame_timeout_s=5.0).start()
    try:
        worst = 0.0
        for _ in range(50):
            t0 = time.perf_counter()
            assert len(reader.read_new()) == 0
            reader.latest(32)
            reader.stats()
            worst = max(worst, time.perf_counter() - t0)
        assert worst < 0.02
    finally:
        reader.stop()


def _calibrated_reader(port: str) -> tuple[CoinFTReader, dict]:
    """A reader taring on samples 10..59 and smoothing over 10, with a random calibration per finger."""
    calibration = {"left": random_calibration(1), "right": random_calibration(2)}
    config = CoinFTReaderConfig(port=port, tare_samples=60, tare_skip_samples=10, moving_average_samples=10)
    return CoinFTReader(config, calibrations=calibration), calibration


def test_tare_calibration_and_moving_average_are_applied(make_device):
    reader, calibration = _calibrated_reader(make_device().port)
    with reader:
        assert reader.wait_tared(timeout_s=3.0)
        assert reader.wait_for_samples(150, timeout_s=3.0)
        samples = reader.history()
    raw = samples.raw_counts.astype(np.float64)
    tare = tare_offsets(raw, skip=10, total=60)
    np.testing.assert_allclose(reader.tare, tare)
    assert np.all(np.isnan(samples.counts_tared[:60])) and np.all(np.isnan(samples.wrench[:60]))
    np.testing.assert_allclose(samples.counts_tared[60:], raw[60:] - tare, atol=1e-2)
    unsmoothed = np.stack([calibration[f].calibrate(raw[60:, i] - tare[i]) for i, f in enumerate(("left", "right"))], axis=1)
    expected, _ = causal_moving_average(np.zeros((0, 2, 6)), unsmoothed, 10)
    # 1e-6: float32 matrix products round differently for different batch sizes.
    np.testing.assert_allclose(samples.wrench[60:], expected, atol=1e-6)
    np.testing.assert_allclose(samples.left[60:], expected[:, 0], atol=1e-6)
    assert np.ptp(samples.right[60:], axis=0).max() > 0  # the signal moves


def test_retare_measures_a_new_tare_and_smooths_only_what_follows_it(make_device):
    reader, calibration = _calibrated_reader(make_device().port)
    with reader:
        assert reader.wait_tared(timeout_s=3.0)
        assert reader.wait_for_samples(200, timeout_s=3.0)
        first_tare = reader.tare
        reader.retare()
        assert reader.tare is None
        assert reader.wait_tared(timeout_s=3.0)
        count = reader.sample_count
        assert reader.wait_for_samples(count + 60, timeout_s=3.0)
        samples = reader.history()
    raw = samples.raw_counts.astype(np.float64)
    start = 60 + int(np.flatnonzero(np.isnan(samples.counts_tared[60:, 0, 0]))[0])  # the new tare window's first sample
    tare = tare_offsets(raw[start:], skip=10, total=60)
    np.testing.assert_allclose(reader.tare, tare)
    assert not np.allclose(tare, first_tare)  # the counts moved on: a new measurement, not the old one
    after = start + 60
    np.testing.assert_allclose(samples.counts_tared[after:], raw[after:] - tare, atol=1e-2)
    unsmoothed = np.stack([calibration[f].calibrate(raw[after:, i] - tare[i]) for i, f in enumerate(("left", "right"))], axis=1)
    expected, _ = causal_moving_average(np.zeros((0, 2, 6)), unsmoothed, 10)  # no wrench of the old tare in the window
    np.testing.assert_allclose(samples.wrench[after:], expected, atol=1e-6)


def test_idle_pauses_the_watchdog_and_stream_resumes(make_device):
    device = make_device()
    with _reader(device.port) as reader:
        assert reader.wait_for_samples(30, timeout_s=3.0)
        reader.idle()
        wait_until(lambda: not device.streaming, 1.0)
        time.sleep(0.6)  # longer than the silence timeout: idle is not a failure
        assert reader.error is None
        count = reader.sample_count
        reader.stream()
        assert reader.wait_for_samples(count + 30, timeout_s=3.0)
        assert device.commands == ["i", "s", "i", "s"]


def test_reconnect_after_a_hang_up_keeps_history_and_tare(make_device):
    first = make_device(hangup_after_frames=80)
    reader = _reader(first.port, tare_samples=40, tare_skip_samples=10, buffer_samples=10_000).start()
    try:
        wait_until(lambda: reader.error is not None, timeout_s=3.0)
        old = reader.history()
        tare = reader.tare
        second = make_device()  # the device came back on another port (USB re-enumeration)
        reader.reconnect(port=second.port)
        assert reader.error is None
        wait_until(lambda: second.commands == ["i", "s"], timeout_s=1.0)
        assert reader.wait_for_samples(len(old) + 60, timeout_s=3.0)
        history = reader.history()
        np.testing.assert_array_equal(history.raw_counts[: len(old)], old.raw_counts)
        np.testing.assert_array_equal(history.seq, np.arange(len(history)))
        np.testing.assert_allclose(reader.tare, tare)
        assert not np.isnan(history.counts_tared[len(old) :]).any()  # no second tare window
    finally:
        reader.stop()


def test_single_sensor_framing_and_finger_names(make_device):
    device = make_device(framing=Framing.SINGLE)
    config = CoinFTReaderConfig(port=device.port, framing="single", fingers=("right",), tare_samples=0)
    with CoinFTReader(config, calibrations={"right": random_calibration(0)}) as reader:
        assert reader.wait_for_samples(40, timeout_s=3.0)
        samples = reader.read_new()
    assert samples.raw_counts.shape[1:] == (1, 12)
    np.testing.assert_array_equal(samples.raw_counts, np.stack(device.intact_frames()[: len(samples)]))
    assert samples.right.shape == (len(samples), 6) and np.all(np.isfinite(samples.right))
    with pytest.raises(KeyError, match="carries \\('right',\\)"):
        _ = samples.left


def test_ring_overrun_is_reported_and_read_new_never_repeats(make_device):
    device = make_device(rate_hz=2000.0)
    with _reader(device.port, buffer_samples=50, sample_rate_hz=2000.0) as reader:
        first = reader.read_new()
        assert reader.wait_for_samples(len(first) + 200, timeout_s=3.0)
        late = reader.read_new()
        assert late.missed > 0 and len(late) <= 50
        assert late.seq[0] == first.seq[-1] + 1 + late.missed if len(first) else late.seq[0] == late.missed
        again = reader.read_new()
        assert len(again) == 0 or again.seq[0] == late.seq[-1] + 1


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("framing", "triple", "framing must be one of"),
        ("buffer_samples", 0, "buffer_samples"),
        ("tare_skip_samples", 1000, "tare_skip_samples"),
        ("moving_average_samples", 0, "moving_average_samples"),
        ("frame_timeout_s", 0.0, "frame_timeout_s"),
        ("fingers", ("left",), "fingers must name 2"),
    ],
)
def test_bad_config_names_the_field(field, value, match):
    with pytest.raises(ValueError, match=match):
        CoinFTReaderConfig(port="/dev/ttyACM0", **{field: value})


def test_a_late_burst_keeps_its_stamps_ordered_in_the_per_finger_csv(tmp_path):
    """A reader starved by a busy CPU reads a burst of frames at once; their back-spread stamps are pushed past
    the previous sample, and they must stay strictly increasing once written at the CSV's microseconds
    (a 1 us step printed two samples at one time: once in CI)."""
    from lerobot_umift.sensors.coinft.reader import MIN_STAMP_STEP_S, arrival_stamps
    from lerobot_umift.sensors.coinft.recording import FingerCsvWriter, read_finger_csv

    rng = np.random.default_rng(0)
    writer = FingerCsvWriter(tmp_path / "coinft_left.csv")
    last, wall_anchor, mono_anchor = 500.0, 1_797_855_370.0 + rng.random(), 400.0
    written = []
    for _ in range(200):
        count = int(rng.integers(1, 120))
        now = last + rng.uniform(0.0, 0.01)  # up to 120 frames read within 10 ms of the previous read
        stamps = arrival_stamps(now, count, 1 / 360, last)
        assert np.all(np.diff(np.concatenate([[last], stamps])) >= MIN_STAMP_STEP_S * (1 - 1e-6))
        assert stamps[-1] >= now  # the newest is never stamped before it was read
        last = float(stamps[-1])
        wall = wall_anchor + (stamps - mono_anchor)
        writer.write(wall, np.zeros((count, 6)), np.zeros((count, 12)))
        written.append(wall)
    writer.close()
    times = read_finger_csv(tmp_path / "coinft_left.csv")["timestamp"]
    assert len(times) == sum(map(len, written))
    assert np.all(np.diff(times) > 0)


def test_a_frame_is_stamped_when_it_was_sent_not_when_its_successor_began(make_device):
    """The parser holds each frame until the next header arrives (one period later): at 20 Hz that hold is
    50 ms, and the stamps must not carry it."""
    device = make_device(rate_hz=20.0)
    reader = _reader(device.port, sample_rate_hz=20.0).start()
    try:
        assert reader.wait_for_samples(12, timeout_s=5.0)
        samples = reader.read_new()
    finally:
        reader.stop()
    sent = {frame.tobytes(): t for frame, t in zip(device.intact_frames(), device.sent_times)}
    lag = [t - sent[raw.tobytes()] for raw, t in zip(samples.raw_counts, samples.t_monotonic_s)]
    assert abs(float(np.median(lag))) < 0.02, lag  # 0.05 s when stamped at the successor's arrival


def test_frames_read_on_time_keep_their_arrival_spacing():
    from lerobot_umift.sensors.coinft.reader import arrival_stamps

    stamps = arrival_stamps(10.0, 4, 0.01, last_stamp_s=9.5)
    np.testing.assert_allclose(stamps, [9.97, 9.98, 9.99, 10.0])
