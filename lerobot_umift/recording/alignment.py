"""Time alignment of the UMI-FT streams (SPEC 3): by timestamp, never by index.

Every stream keeps its own timestamps (seconds on the laptop clock after the phone's clock
offset is applied). A dataset frame at time ``t`` takes, from each stream, the latest sample at
or before ``t``; the 360 Hz finger wrenches are kept whole: each frame carries every sample of
its period ``(t_previous, t]`` in a fixed-size block, plus the policy's strided window.
"""

from __future__ import annotations

import numpy as np

from lerobot_umift.features import WRENCH_WINDOW_LENGTH, WRENCH_WINDOW_STRIDE


def index_at_or_before(sample_times_s: np.ndarray, query_times_s: np.ndarray | float) -> np.ndarray:
    """Index of the latest sample with time <= each query (-1 where there is none). Times must be sorted."""
    times = np.asarray(sample_times_s, dtype=float)
    return np.searchsorted(times, np.asarray(query_times_s, dtype=float), side="right") - 1


def wrench_window(
    sample_times_s: np.ndarray,
    wrenches: np.ndarray,
    frame_time_s: float,
    length: int = WRENCH_WINDOW_LENGTH,
    stride: int = WRENCH_WINDOW_STRIDE,
) -> np.ndarray:
    """The policy's force window at a frame: ``length`` samples ``stride`` apart ending at the latest
    sample at or before the frame, oldest first (SPEC 6). Before the first sample the window repeats
    the earliest one; with no sample at all it is zeros (the sensor reads nothing: tared rest)."""
    values = np.asarray(wrenches, dtype=np.float32)
    last = int(index_at_or_before(sample_times_s, frame_time_s))
    if last < 0:
        return np.zeros((length, values.shape[1]), dtype=np.float32)
    indices = last - stride * np.arange(length - 1, -1, -1)
    return values[np.clip(indices, 0, None)]


def wrench_block(
    sample_times_s: np.ndarray,
    wrenches: np.ndarray,
    frame_time_s: float,
    previous_frame_time_s: float,
    rows: int,
) -> tuple[np.ndarray, int]:
    """Every sample in ``(previous_frame_time_s, frame_time_s]`` as a ``(rows, 1 + D)`` block.

    Column 0 is the sample time relative to the frame (s, <= 0); unused rows are NaN. Returns the
    block and how many samples did not fit (0 unless ``rows`` is too small for the sample rate).
    """
    times = np.asarray(sample_times_s, dtype=float)
    values = np.asarray(wrenches, dtype=np.float32)
    start = int(np.searchsorted(times, previous_frame_time_s, side="right"))
    stop = int(np.searchsorted(times, frame_time_s, side="right"))
    count = stop - start
    kept = min(count, rows)
    block = np.full((rows, 1 + values.shape[1]), np.nan, dtype=np.float32)
    # Keep the newest samples when overflowing: they are the ones the policy window needs.
    first = stop - kept
    block[:kept, 0] = times[first:stop] - frame_time_s
    block[:kept, 1:] = values[first:stop]
    return block, count - kept


def unblock(blocks: np.ndarray, frame_times_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`wrench_block` over an episode: blocks (F, rows, 1 + D) -> (times (N,), values (N, D)).

    The samples come out in recorded order: the valid rows of each block, block after block (consecutive
    blocks are disjoint and ordered by construction), never re-sorted by a rebuilt time. A block's
    ``dt_s`` is relative to the moment the frame was captured, while a dataset ``timestamp`` is the
    nominal ``frame_index / fps`` of lerobot-record: after a late capture the block reaches back further
    than one frame period. Its times are then scaled into ``(previous frame, frame]``, so the times stay
    increasing and each frame's newest sample is the latest at or before the frame's timestamp. Blocks
    that fit their period to within a sample (every on-time frame) keep ``frame time + dt_s`` unchanged.
    """
    blocks = np.asarray(blocks, dtype=float)
    frame_times = np.asarray(frame_times_s, dtype=float)
    dt = blocks[..., 0].copy()
    valid = ~np.isnan(dt)
    if valid.sum() > 1:
        within = np.diff(dt, axis=1)[valid[:, 1:] & valid[:, :-1]]
        spacing_s = float(np.median(within)) if within.size else 0.0
        for k in range(1, len(frame_times)):
            if not valid[k].any():
                continue
            period_s = frame_times[k] - frame_times[k - 1]
            reach_s = -float(np.min(dt[k][valid[k]]))
            # Late by more than a sample: an on-time block reaches back up to one period (exactly one once
            # its float32 ``dt_s`` is rounded), and is left as it is.
            if period_s > 0 and reach_s > period_s + spacing_s:
                # The previous capture lies between the previous block's last sample and this block's first:
                # about half a sample spacing before the first, which lands just after the previous frame.
                dt[k] *= period_s / (reach_s + max(spacing_s, 1e-3 * period_s) / 2)
    times = (dt + frame_times[:, None])[valid]
    return times, blocks[..., 1:][valid]


def estimate_clock_offset_s(
    reference_times_s: np.ndarray,
    reference_signal: np.ndarray,
    other_times_s: np.ndarray,
    other_signal: np.ndarray,
    max_offset_s: float = 0.5,
    resolution_s: float = 0.002,
) -> float:
    """Offset to add to ``other_times_s`` so two recordings of the same event line up.

    Cross-correlates the two (z-scored) signals resampled on a common grid: e.g. the phone's
    ARKit speed against the wrist IMU, or a tap seen by both CoinFTs and the phone's pose. Returns
    the lag maximising the correlation within ``+-max_offset_s``.
    """
    start = max(reference_times_s[0], other_times_s[0] - max_offset_s)
    stop = min(reference_times_s[-1], other_times_s[-1] + max_offset_s)
    if stop - start <= 2 * max_offset_s:
        raise ValueError("the two recordings overlap too little to estimate a clock offset; record a longer common span")
    grid = np.arange(start, stop, resolution_s)
    reference = np.interp(grid, reference_times_s, reference_signal)
    reference = (reference - reference.mean()) / (reference.std() + 1e-12)
    best_offset, best_score = 0.0, -np.inf
    for offset in np.arange(-max_offset_s, max_offset_s + resolution_s / 2, resolution_s):
        other = np.interp(grid, np.asarray(other_times_s) + offset, other_signal)
        other = (other - other.mean()) / (other.std() + 1e-12)
        score = float(np.mean(reference * other))
        if score > best_score:
            best_offset, best_score = float(offset), score
    return best_offset
