"""The public per-finger CoinFT CSV format, and recording a live reader into it.

One CSV per finger, ``coinft_<finger>.csv``, one row per sample:
``timestamp, Fx, Fy, Fz, Mx, My, Mz, C1 .. C12`` where ``timestamp`` is wall-clock seconds
(Unix epoch; SPEC 2: the public collection stamped samples with synchronised wall-clock time),
the wrench is in N and N·m in the finger's sensor frame (empty when the finger has no
calibration) and ``C1..C12`` are the tared counts, i.e. the calibration's input, so a recording
paired with a reference sensor is directly a calibration CSV. ``coinft_meta.json`` beside them
holds the tare (raw = C + tare), the port, framing, calibration sources and drop counters.
Rows are flushed as they are written: a dropout loses nothing already recorded, and a
recording never writes over an earlier one's files.
"""

from __future__ import annotations

import csv
import json
import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from lerobot_umift.sensors.coinft.calibration import COUNT_COLUMNS, WRENCH_AXES
from lerobot_umift.sensors.coinft.errors import CoinFTError
from lerobot_umift.sensors.coinft.reader import CoinFTReader, CoinFTSamples

CSV_COLUMNS: tuple[str, ...] = ("timestamp",) + WRENCH_AXES + COUNT_COLUMNS
META_NAME = "coinft_meta.json"

logger = logging.getLogger(__name__)


def finger_csv_path(directory: str | Path, finger: str) -> Path:
    """Where the CSV of ``finger`` lives in a recording folder."""
    return Path(directory) / f"coinft_{finger}.csv"


class FingerCsvWriter:
    """Appends samples of one finger to its CSV (header written on open, rows flushed per batch).

    An existing file is refused (an earlier recording is never written over) unless ``overwrite``.
    """

    def __init__(self, path: str | Path, overwrite: bool = False) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._handle = self.path.open("w" if overwrite else "x", newline="")
        except FileExistsError:
            raise CoinFTError(
                f"{self.path} already exists: record into a new folder, or move the earlier recording away first"
            ) from None
        self._writer = csv.writer(self._handle)
        self._writer.writerow(CSV_COLUMNS)
        self.rows = 0

    def write(self, t_wall_s: np.ndarray, wrench: np.ndarray, counts_tared: np.ndarray) -> None:
        """Write N rows: wall times (N,), wrenches (N, 6) (NaN -> empty) and tared counts (N, 12)."""
        for t, w, c in zip(t_wall_s, wrench, counts_tared):
            wrench_cells = ["" if np.isnan(v) else f"{v:.6g}" for v in w]
            self._writer.writerow([f"{t:.6f}", *wrench_cells, *(f"{v:.6g}" for v in c)])
        self.rows += len(t_wall_s)
        self._handle.flush()

    def close(self) -> None:
        """Close the file."""
        self._handle.close()


def _parse_row(row: list[str]) -> list[float] | None:
    """One CSV row as floats (an empty wrench cell is NaN), or None when it is short or not numeric."""
    if len(row) < len(CSV_COLUMNS):
        return None
    try:
        values = [float(v) if v != "" else np.nan for v in row[: len(CSV_COLUMNS)]]
    except ValueError:
        return None
    return None if np.isnan(values[0]) else values  # every row has its time stamp


def read_finger_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read a per-finger CSV: ``timestamp`` (N,), ``wrench`` (N, 6) (NaN where empty), ``counts`` (N, 12).

    A torn last row (the recorder stopped mid-write) is left out with a warning; a broken row
    anywhere else is an error naming its line, since the rows after it cannot be trusted.
    """
    path = Path(path)
    with path.open(newline="") as handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if header is None or [h.strip() for h in header[: len(CSV_COLUMNS)]] != list(CSV_COLUMNS):
            raise CoinFTError(f"{path} is not a CoinFT finger CSV: its header must be {', '.join(CSV_COLUMNS)}")
        lines = [(reader.line_num, row) for row in reader if row]
    rows = []
    for index, (line, row) in enumerate(lines):
        values = _parse_row(row)
        if values is not None:
            rows.append(values)
        elif index == len(lines) - 1:
            logger.warning("%s line %d: torn last row left out (%d cells: %s)", path, line, len(row), ",".join(row)[:80])
        else:
            raise CoinFTError(
                f"{path} line {line} is not a row of {len(CSV_COLUMNS)} numbers ({', '.join(CSV_COLUMNS[:2])} .. "
                f"{CSV_COLUMNS[-1]}): repair or delete that line"
            )
    data = np.asarray(rows, dtype=np.float64).reshape(-1, len(CSV_COLUMNS))
    return {"timestamp": data[:, 0], "wrench": data[:, 1:7], "counts": data[:, 7:]}


def refuse_earlier_recording(directory: str | Path) -> None:
    """Raise CoinFTError when ``directory`` already holds a recording's files (CSVs or meta)."""
    directory = Path(directory)
    found = sorted(directory.glob("coinft_*.csv")) + ([directory / META_NAME] if (directory / META_NAME).exists() else [])
    if found:
        names = ", ".join(path.name for path in found)
        raise CoinFTError(f"{directory} already holds a recording ({names}): record into a new folder, or move those files away")


@dataclass
class RecordingSummary:
    """What a recording wrote and how the link behaved.

    ``missed_samples`` counts samples per finger the reader received but that left its ring buffer
    before the recorder copied them (the recording loop stalled for longer than the ring holds):
    they are not in the CSVs, and the recording is reported as incomplete.
    """

    directory: str
    samples: int
    duration_s: float
    rate_hz: float
    dropped_frames: int
    dropped_bytes: int
    error: str | None = None
    missed_samples: int = 0


def record(
    reader: CoinFTReader, directory: str | Path, duration_s: float, poll_s: float = 0.05, on_batch=None
) -> RecordingSummary:
    """Record ``duration_s`` seconds of a started, tared reader into ``directory`` (per-finger CSVs + meta).

    A reader failure ends the recording early; every row received until then is kept, and the
    failure is reported in the summary (and the meta file) rather than raised. Ctrl-C ends it
    the same way (the meta file, with the tare, is still written) and is then raised again.
    Files of an earlier recording in ``directory`` are refused, never written over.
    """
    directory = Path(directory)
    refuse_earlier_recording(directory)
    directory.mkdir(parents=True, exist_ok=True)
    writers = {finger: FingerCsvWriter(finger_csv_path(directory, finger)) for finger in reader.fingers}
    reader.read_new()  # start from now: the tare window is not part of the recording
    started = time.monotonic()
    first_t = last_t = None
    error: str | None = None
    interrupted = False
    total = missed = 0

    def write(samples: CoinFTSamples) -> None:
        nonlocal first_t, last_t, total, missed
        missed += samples.missed
        keep = ~np.isnan(samples.counts_tared[:, 0, 0])
        if not keep.any():
            return
        for s, finger in enumerate(samples.fingers):
            writers[finger].write(samples.t_wall_s[keep], samples.wrench[keep, s], samples.counts_tared[keep, s])
        first_t = samples.t_monotonic_s[keep][0] if first_t is None else first_t
        last_t = samples.t_monotonic_s[keep][-1]
        total += int(keep.sum())
        if on_batch is not None:
            on_batch(samples, total)

    try:
        while time.monotonic() - started < duration_s:
            write(reader.read_new())
            time.sleep(poll_s)
        write(reader.read_new())
    except CoinFTError as exc:
        error = str(exc)
    except KeyboardInterrupt:
        interrupted = True
        error = "interrupted (Ctrl-C)"
    finally:
        for writer in writers.values():
            writer.close()
    stats = reader.stats()
    span = (last_t - first_t) if first_t is not None and last_t is not None else 0.0
    if missed and error is None:
        error = (
            f"{missed} samples per finger were lost: the recorder fell more than the reader's ring of "
            f"{reader.config.buffer_samples} samples behind (a stalled disk or CPU); record to a faster disk or "
            "raise --buffer-samples"
        )
    summary = RecordingSummary(
        directory=str(directory),
        samples=total,
        duration_s=float(span),
        rate_hz=float((total + missed - 1) / span) if span > 0 else 0.0,  # the device's rate, gaps included
        dropped_frames=stats.dropped_frames,
        dropped_bytes=stats.dropped_bytes,
        error=error,
        missed_samples=missed,
    )
    tare = reader.tare
    meta = {
        "port": reader.config.port,
        "framing": str(reader.framing),
        "fingers": list(reader.fingers),
        "columns": list(CSV_COLUMNS),
        "timestamp": "wall-clock seconds since the Unix epoch (host clock)",
        "counts": "tared capacitance counts; raw = C + tare",
        "tare": {f: (None if tare is None else tare[i].tolist()) for i, f in enumerate(reader.fingers)},
        "calibration": {f: reader.calibrations[f].source for f in reader.fingers if f in reader.calibrations},
        "moving_average_samples": reader.config.moving_average_samples,
        "summary": asdict(summary),
    }
    (directory / META_NAME).write_text(json.dumps(meta, indent=2))
    if interrupted:
        raise KeyboardInterrupt(f"recording interrupted: {total} samples per finger kept in {directory}")
    return summary
