"""Frame parser: hand-made streams and hypothesis fuzzing of the guarantee stated in framing.py."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from lerobot_umift.sensors.coinft.framing import CHANNELS_PER_SENSOR, FrameParser, Framing, encode_frame

FRAMINGS = [Framing.DUAL, Framing.TEENSY_SINGLE, Framing.SINGLE]


def _frame(framing: Framing, seed: int) -> tuple[np.ndarray, bytes]:
    counts = np.random.default_rng(seed).integers(0, 65536, size=(framing.sensors, CHANNELS_PER_SENSOR))
    return counts.astype(np.uint16), encode_frame(counts, framing)


def _feed_in_chunks(parser: FrameParser, stream: bytes, cuts: list[int]) -> np.ndarray:
    bounds = sorted({0, len(stream), *[c % (len(stream) + 1) for c in cuts]})
    parts = [parser.feed(stream[a:b]) for a, b in itertools.pairwise(bounds)]
    return np.concatenate(parts) if parts else np.zeros((0, parser.framing.sensors, 12), np.uint16)


def _header(framing: Framing) -> bytes:
    return b"\0\0" if framing.header_only else b"\x02"


def _looks_like_frame(stream: bytes, pos: int, framing: Framing) -> bool:
    size, header = framing.frame_bytes, _header(framing)
    confirmed = stream[pos : pos + len(header)] == header and stream[pos + size : pos + size + len(header)] == header
    return confirmed and (framing.header_only or stream[pos + 25] == 0x03)


def _expected_and_unforged(segments: list[tuple[str, bytes]], framing: Framing) -> tuple[list[bytes], bool]:
    """The frames the guarantee promises, and whether the stream is unforged (framing.py's definitions)."""
    stream = b"".join(data for _, data in segments)
    starts, offset = [], 0
    for kind, data in segments:
        if kind == "frame":
            starts.append(offset)
        offset += len(data)
    size = framing.frame_bytes
    header = _header(framing)
    accepted = [s for s in starts if stream[s + size : s + size + len(header)] == header]
    interior = set()
    for s in accepted:
        interior.update(range(s + 1, s + size))
    start_set = set(starts)
    forged = any(_looks_like_frame(stream, q, framing) for q in range(len(stream)) if q not in interior and q not in start_set)
    return [stream[s : s + size] for s in accepted], not forged


def _payloads(frames_bytes: list[bytes], framing: Framing) -> np.ndarray:
    body = b"".join(f[2:] if framing.header_only else f[1:25] for f in frames_bytes)
    return np.frombuffer(body, dtype="<u2").reshape(-1, framing.sensors, 12)


@pytest.mark.parametrize("framing", FRAMINGS)
def test_clean_stream_round_trips(framing):
    frames = [_frame(framing, seed) for seed in range(20)]
    stream = b"".join(data for _, data in frames) + _header(framing)
    parser = FrameParser(framing)
    out = parser.feed(stream)
    np.testing.assert_array_equal(out, np.stack([counts for counts, _ in frames]))
    assert parser.stats.frames == 20 and parser.stats.dropped_bytes == 0 and parser.stats.dropped_frames == 0


def test_dual_frame_is_held_until_the_next_header_proves_it_complete():
    parser = FrameParser(Framing.DUAL)
    counts, data = _frame(Framing.DUAL, 1)
    assert parser.feed(data).shape == (0, 2, 12)
    assert parser.pending_bytes == 50
    np.testing.assert_array_equal(parser.feed(b"\0\0")[0], counts)


def test_torn_frame_is_dropped_and_counted_not_delivered():
    framing = Framing.DUAL
    good = [_frame(framing, seed) for seed in range(4)]
    torn = good[1][1][:21]  # header + 19 payload bytes, then the device restarts its frame
    stream = good[0][1] + torn + good[2][1] + good[3][1] + b"\0\0"
    parser = FrameParser(framing)
    out = parser.feed(stream)
    np.testing.assert_array_equal(out, np.stack([good[0][0], good[2][0], good[3][0]]))
    assert parser.stats.dropped_bytes == 21
    assert parser.stats.dropped_frames == 1 and parser.stats.resyncs == 1


def test_single_framing_resyncs_after_garbage_containing_markers():
    framing = Framing.SINGLE
    good = [_frame(framing, seed) for seed in range(3)]
    garbage = b"\x02\x03boot v1.2\x02\x00\x03\xff"
    stream = garbage + good[0][1] + good[1][1][:10] + good[1][1] + b"\xff" + good[2][1] + b"\x02"
    parser = FrameParser(framing)
    # good[1] is followed by garbage: nothing proves it whole, so it goes with the garbage
    np.testing.assert_array_equal(parser.feed(stream), np.stack([good[0][0], good[2][0]]))
    assert parser.stats.dropped_bytes == len(garbage) + 10 + 26 + 1
    assert parser.stats.resyncs == 2  # the leading garbage, then the torn frame through the 0xff


def test_single_framing_never_delivers_a_torn_frame_whose_payload_holds_a_trailer_byte():
    """A channel reading 768..1023 has the high byte 0x03, the trailer's value: a frame torn short lands
    on it, 25 bytes after its 0x02, and the header alone would accept a corrupt sample."""
    framing = Framing.SINGLE
    counts = [np.full((1, CHANNELS_PER_SENSOR), 20000 + k, np.uint16) for k in range(4)]
    for c in counts:
        c[0, 6] = 900  # 0x0384: the byte 0x03 sits at offset 14 of the frame
    frames = [encode_frame(c, framing) for c in counts]
    stream = frames[0] + frames[1][:11] + frames[2] + frames[3] + b"\x02"  # frame 1 torn after 11 bytes
    out = FrameParser(framing).feed(stream)
    np.testing.assert_array_equal(out, np.stack([counts[0], counts[2], counts[3]]))


def test_encode_rejects_out_of_range_and_wrong_size():
    with pytest.raises(ValueError, match="65535"):
        encode_frame(np.full(24, 70000), Framing.DUAL)
    with pytest.raises(ValueError, match="24 values"):
        encode_frame(np.zeros(12), Framing.DUAL)


def test_random_noise_between_frame_runs_loses_only_the_run_ends():
    """Plain random noise (no hypothesis bias towards zeros): every frame followed by a frame comes through."""
    rng = np.random.default_rng(7)
    framing = Framing.DUAL
    stream, expected = b"", []
    for run in range(30):
        stream += rng.integers(0, 256, size=int(rng.integers(1, 120))).astype(np.uint8).tobytes()
        frames = [_frame(framing, 1000 * run + k) for k in range(int(rng.integers(1, 6)))]
        stream += b"".join(data for _, data in frames)
        expected += [counts for counts, _ in frames[:-1]]
    out = FrameParser(framing).feed(stream)
    np.testing.assert_array_equal(out, np.stack(expected))


# ---------------------------------------------------------------- hypothesis
_chunk_cuts = st.lists(st.integers(min_value=0, max_value=10_000), max_size=12)


@settings(max_examples=300, deadline=None)
@given(stream=st.binary(max_size=600), cuts=_chunk_cuts, framing=st.sampled_from(FRAMINGS))
def test_arbitrary_bytes_never_crash_and_every_byte_is_accounted_for(stream, cuts, framing):
    parser = FrameParser(framing)
    out = _feed_in_chunks(parser, stream, cuts)
    s = parser.stats
    assert out.shape == (s.frames, framing.sensors, 12) and out.dtype == np.uint16
    assert framing.frame_bytes * s.frames + s.dropped_bytes + parser.pending_bytes == s.bytes_in == len(stream)
    assert parser.pending_bytes <= framing.frame_bytes + 1
    whole = FrameParser(framing)
    np.testing.assert_array_equal(whole.feed(stream), out)  # chunking never changes the result
    assert whole.stats == s


# Noise is either arbitrary bytes or a torn frame (a real frame cut short), the two real failure modes.
def _segments(framing: Framing):
    frame = st.lists(st.integers(0, 65535), min_size=framing.sensors * 12, max_size=framing.sensors * 12).map(
        lambda counts: ("frame", encode_frame(np.array(counts), framing))
    )
    garbage = st.binary(min_size=1, max_size=80).map(lambda data: ("noise", data))
    torn = st.tuples(frame, st.integers(1, framing.frame_bytes - 1)).map(lambda t: ("noise", t[0][1][: t[1]]))
    return st.lists(st.one_of(frame, frame, garbage, torn), max_size=14)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
@given(data=st.data(), framing=st.sampled_from(FRAMINGS), cuts=_chunk_cuts)
def test_every_intact_frame_in_unforged_noise_is_recovered_exactly(data, framing, cuts):
    segments = data.draw(_segments(framing))
    expected, unforged = _expected_and_unforged(segments, framing)
    assume(unforged)
    stream = b"".join(chunk for _, chunk in segments)
    out = _feed_in_chunks(FrameParser(framing), stream, cuts)
    np.testing.assert_array_equal(out, _payloads(expected, framing))
