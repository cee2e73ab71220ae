"""Whether the phone's clock agrees with the laptop's: a first sample's stamp against its arrival time.

The phone stamps its messages with its own clock; ``phone_clock_offset_s`` (laptop minus phone time)
puts them on the laptop's. A wrong offset looks like a stale or missing stream later on, so the first
sample of each stream is checked where it arrives, and the error gives the offset that would fit.
"""

from __future__ import annotations

PHONE_CLOCK_TOLERANCE_S = 0.5
"""A first phone sample stamped further than this from the laptop clock at its arrival is a clock offset,
not latency (the live stream's own delay is tens of milliseconds)."""


class PhoneClockError(RuntimeError):
    """The phone's stamps are far from the laptop clock: ``phone_clock_offset_s`` is wrong."""


def check_phone_clock_skew(
    stream: str, stamp_s: float, arrival_s: float, phone_clock_offset_s: float, offset_flags: tuple[str, ...]
) -> None:
    """Raise :class:`PhoneClockError` if a phone sample's offset-corrected stamp is far from its arrival.

    Args:
        stream: the stream's name, for the message.
        stamp_s: the sample's stamp on the laptop clock (phone stamp + ``phone_clock_offset_s``).
        arrival_s: the laptop clock when the sample arrived.
        phone_clock_offset_s: the offset already applied to ``stamp_s``.
        offset_flags: the command-line flags that set the offset, each named with the value that fits.
    """
    skew_s = arrival_s - stamp_s
    if abs(skew_s) <= PHONE_CLOCK_TOLERANCE_S:
        return
    needed = phone_clock_offset_s + skew_s
    where = "behind" if skew_s > 0 else "ahead of"
    flags = " and ".join(f"{flag}={needed:.3f}" for flag in offset_flags)
    raise PhoneClockError(
        f"the phone's first {stream} sample is stamped {abs(skew_s):.2f} s {where} the laptop clock at its arrival "
        f"(with phone_clock_offset_s={phone_clock_offset_s:g}): the phone clock is not synchronised, this is not "
        f"a dropout. Synchronise both clocks (NTP), or pass {flags} (laptop time minus phone time)"
    )
