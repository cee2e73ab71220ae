"""Recording a live reader: samples that left the reader's ring before the recorder copied them are
reported, never lost without a word."""

from __future__ import annotations

import json

from lerobot_umift.sensors.coinft.reader import CoinFTReader, CoinFTReaderConfig
from lerobot_umift.sensors.coinft.recording import finger_csv_path, read_finger_csv, record


def test_a_recorder_slower_than_the_ring_reports_the_lost_samples(make_device, tmp_path):
    device = make_device()
    # a ring of 30 samples (83 ms at 360 Hz) read every 0.3 s: most samples leave it unread
    reader = CoinFTReader(CoinFTReaderConfig(port=device.port, tare_samples=0, buffer_samples=30))
    reader.start()
    try:
        summary = record(reader, tmp_path / "rec", duration_s=1.0, poll_s=0.3)
    finally:
        reader.stop()
    rows = len(read_finger_csv(finger_csv_path(tmp_path / "rec", "left"))["timestamp"])
    assert rows == summary.samples
    assert summary.missed_samples > rows  # more were lost than kept
    assert "--buffer-samples" in summary.error and str(summary.missed_samples) in summary.error
    # the rate is the device's, gaps included, not the rows' (about 360 Hz, not about 100)
    assert 250 < summary.rate_hz < 450
    meta = json.loads((tmp_path / "rec" / "coinft_meta.json").read_text())
    assert meta["summary"]["missed_samples"] == summary.missed_samples


def test_a_recorder_that_keeps_up_misses_nothing(make_device, tmp_path):
    device = make_device()
    reader = CoinFTReader(CoinFTReaderConfig(port=device.port, tare_samples=0))
    reader.start()
    try:
        summary = record(reader, tmp_path / "rec", duration_s=0.5)
    finally:
        reader.stop()
    assert summary.missed_samples == 0 and summary.error is None
    assert summary.samples > 100
