"""Timestamp alignment, the lossless wrench block and the frame assembler."""

from __future__ import annotations

import numpy as np
import pytest

from lerobot_umift.recording.alignment import (
    estimate_clock_offset_s,
    index_at_or_before,
    unblock,
    wrench_block,
    wrench_window,
)
from lerobot_umift.recording.assembler import AssemblerConfig, FrameAssembler, StreamDropout
from lerobot_umift.geometry import make_transform, matrix_to_pose9


def test_index_at_or_before_takes_the_latest_earlier_sample():
    times = np.array([0.0, 0.1, 0.2, 0.3])
    assert index_at_or_before(times, 0.15) == 1
    assert index_at_or_before(times, 0.2) == 2  # at: inclusive
    assert index_at_or_before(times, -0.01) == -1
    assert index_at_or_before(times, [0.05, 0.31]).tolist() == [0, 3]


def test_wrench_window_is_strided_and_oldest_first():
    times = np.arange(200) / 360.0
    values = np.arange(200, dtype=np.float32)[:, None] * np.ones((1, 12), dtype=np.float32)
    window = wrench_window(times, values, frame_time_s=times[150] + 1e-4)
    assert window.shape == (32, 12)
    assert window[-1, 0] == 150 and window[-2, 0] == 146 and window[0, 0] == 150 - 4 * 31
    early = wrench_window(times, values, frame_time_s=times[10])
    assert early[-1, 0] == 10 and early[0, 0] == 0  # padded with the first sample
    assert np.all(wrench_window(times, values, frame_time_s=-1.0) == 0)


def test_wrench_block_holds_exactly_the_frame_period():
    times = 5.0 + np.arange(100) / 360.0
    values = np.arange(100 * 12, dtype=np.float32).reshape(100, 12)
    block, overflow = wrench_block(times, values, frame_time_s=times[60], previous_frame_time_s=times[24], rows=54)
    valid = ~np.isnan(block[:, 0])
    assert valid.sum() == 36 and overflow == 0
    assert np.allclose(block[valid, 1:], values[25:61])
    assert np.allclose(block[valid, 0], times[25:61] - times[60], atol=1e-6)
    assert np.all(block[valid, 0] <= 0)
    small, overflow = wrench_block(times, values, times[60], times[24], rows=30)
    assert overflow == 6 and np.allclose(small[:, 1:], values[31:61])  # keeps the newest


def test_unblock_restores_the_stream():
    times = np.arange(360) / 360.0
    values = np.random.default_rng(0).normal(size=(360, 12)).astype(np.float32)
    frame_times = np.arange(1, 11) / 10.0 - 1e-6
    blocks = [wrench_block(times, values, t, t - 0.1, 54)[0] for t in frame_times]
    restored_times, restored = unblock(np.stack(blocks), frame_times)
    count = int(index_at_or_before(times, frame_times[-1])) + 1
    assert len(restored) == count
    assert np.allclose(restored, values[:count]) and np.allclose(restored_times, times[:count], atol=1e-5)


def test_unblock_leaves_on_time_blocks_exactly_where_they_were():
    """Frames on a 0.1 s grid with a 360 Hz stream whose samples fall on the frame times: a block's oldest
    sample sits one period back once its float32 dt_s is rounded, which is on time, not a late capture
    (such blocks were rescaled once, shifting every simulated recording's labels)."""
    times = np.arange(1, 361) / 360.0
    values = np.random.default_rng(1).normal(size=(360, 12)).astype(np.float32)
    frame_times = np.arange(1, 11) / 10.0
    blocks = np.stack([wrench_block(times, values, t, t - 0.1, 54)[0] for t in frame_times])
    assert np.nanmin(blocks[1:, :, 0]) <= -0.1 + 1e-9  # the rounding that reaches one period back
    restored_times, _ = unblock(blocks, frame_times)
    expected = (blocks[:, :, 0].astype(float) + frame_times[:, None])[~np.isnan(blocks[:, :, 0])]
    np.testing.assert_array_equal(restored_times, expected)


def test_clock_offset_is_recovered_from_a_shared_event():
    t = np.arange(0, 4, 1 / 360.0)
    bump = np.exp(-((t - 2.0) ** 2) / 0.001)
    phone_times = np.arange(0, 4, 1 / 60.0)
    phone_signal = np.exp(-((phone_times - 2.0 + 0.137) ** 2) / 0.001)  # the phone clock runs 0.137 s behind
    assert estimate_clock_offset_s(t, bump, phone_times, phone_signal) == pytest.approx(0.137, abs=0.004)
    with pytest.raises(ValueError, match="overlap"):
        estimate_clock_offset_s(t[:100], bump[:100], phone_times[:5], phone_signal[:5])


def filled_assembler(until_s: float = 1.0, wrench_until_s: float | None = None, wrench_stale_after_s: float = 0.1) -> FrameAssembler:
    config = AssemblerConfig(fps=10.0, camera_T_tcp=tuple(map(tuple, np.eye(4)))).with_stale_after("wrench", wrench_stale_after_s)
    assembler = FrameAssembler(config)
    for t in np.arange(0, until_s, 1 / 30):
        assembler.streams["rgb"].append(t, np.full((4, 4, 3), int(t * 100), np.uint8))
        assembler.streams["depth"].append(t, np.full((4, 4), t, np.float32))
        assembler.streams["pose"].append(t, make_transform(translation=[t, 0, 0]))
        assembler.streams["width"].append(t, np.array([0.05]))
    wrench_times = np.arange(0, wrench_until_s or until_s, 1 / 360)
    assembler.streams["wrench"].extend(wrench_times, np.arange(len(wrench_times))[:, None] * np.ones((1, 12), np.float32))
    return assembler


def test_frame_takes_the_latest_sample_at_or_before_its_time():
    assembler = filled_assembler()
    frame = assembler.assemble(0.51)
    assert np.allclose(frame.state[:9], matrix_to_pose9(make_transform(translation=[0.5, 0, 0])), atol=1e-6)
    assert frame.rgb[0, 0, 0] == 50 and frame.depth_m.shape == (4, 4, 1)
    assert frame.state[9] == pytest.approx(0.05)
    assert frame.state[10] == int(0.51 * 360)  # latest wrench sample index


def test_late_samples_are_carried_by_the_next_frame_not_lost():
    assembler = filled_assembler(until_s=0.5, wrench_until_s=0.3)
    first = assembler.assemble(0.3)
    # Samples stamped before 0.3 s that reach the buffer only now (transport latency).
    late_times = np.arange(0.3, 0.5, 1 / 360)
    assembler.streams["wrench"].extend(late_times, np.full((len(late_times), 12), -1.0, np.float32))
    second = assembler.assemble(0.4)
    indices = np.concatenate([b[~np.isnan(b[:, 0]), 1] for b in (first.wrench_block, second.wrench_block)])
    assert len(indices) == len(set(indices.tolist()) - {-1.0}) + np.sum(indices == -1.0)  # no duplicates
    assert np.sum(indices == -1.0) == np.sum(late_times <= 0.4)


def test_a_silent_stream_is_a_dropout():
    assembler = filled_assembler(until_s=1.0, wrench_until_s=0.5)
    assembler.assemble(0.55)
    with pytest.raises(StreamDropout, match="wrench stream has been silent"):
        assembler.assemble(0.7)
    with pytest.raises(StreamDropout, match="no rgb sample"):
        filled_assembler().assemble(-1.0)


def test_the_wrench_dropout_limit_is_the_configured_one():
    assembler = filled_assembler(until_s=1.2, wrench_until_s=0.5, wrench_stale_after_s=0.4)
    frame = assembler.assemble(0.85)  # 0.35 s without a wrench sample: within 0.4 s
    assert frame.state[10] == len(np.arange(0, 0.5, 1 / 360)) - 1  # still the newest sample
    with pytest.raises(StreamDropout, match=r"wrench stream has been silent for 0\.4\d s \(limit 0\.4 s\)"):
        assembler.assemble(0.95)
    assert dict(assembler.config.stale_after_s)["rgb"] == 0.5  # the other streams keep theirs


@pytest.mark.parametrize(
    ("stale_after_s", "message"),
    [
        ((("rgb", 0.5), ("depth", 0.5), ("pose", 0.5), ("width", 0.5)), r"one limit per stream"),
        ((("rgb", 0.5), ("depth", 0.5), ("pose", 0.5), ("width", 0.5), ("wrench", 0.0)), r"positive seconds, got \{'wrench': 0\.0\}"),
    ],
)
def test_bad_dropout_limits_name_the_stream(stale_after_s, message):
    with pytest.raises(ValueError, match=message):
        AssemblerConfig(stale_after_s=stale_after_s)
    with pytest.raises(ValueError, match="unknown stream 'force'"):
        AssemblerConfig().with_stale_after("force", 1.0)
