"""``umift coinft``: stream and record against an emulated device, calibrate on a synthetic CSV."""

from __future__ import annotations

import csv
import json

import numpy as np

from lerobot_umift.cli import main
from lerobot_umift.sensors.coinft.calibration import load_calibration
from lerobot_umift.sensors.coinft.recording import CSV_COLUMNS, finger_csv_path, read_finger_csv
from lerobot_umift.sensors.coinft.calibration import COUNT_COLUMNS

from .conftest import random_calibration, wait_until


def _saved_calibrations(tmp_path):
    paths = {}
    for seed, finger in enumerate(("left", "right")):
        paths[finger] = random_calibration(seed).save(tmp_path / f"cal_{finger}")
    return paths


def test_stream_prints_live_wrenches_rate_and_drops(make_device, tmp_path, capsys):
    device = make_device(garbage_every=40)
    cal = _saved_calibrations(tmp_path)
    rc = main(
        [
            "coinft",
            "stream",
            "--port",
            device.port,
            "--duration",
            "0.8",
            "--print-hz",
            "10",
            "--tare-samples",
            "40",
            "--left-calibration",
            str(cal["left"]),
            "--right-calibration",
            str(cal["right"]),
        ]
    )
    out = capsys.readouterr().out
    assert rc == 0
    lines = [line for line in out.splitlines() if " Hz" in line]
    assert len(lines) >= 5
    last = lines[-1]
    rate = float(last.split()[2])
    assert 250 < rate < 450
    assert "dropped" in last and " L " in f" {last}" and " R " in last and last.count(" N ") == 2
    assert "taring on 40 samples" in out
    wait_until(lambda: not device.streaming, timeout_s=2.0)  # the emulator reads the stop on its own thread
    assert device.commands[:2] == ["i", "s"] and device.commands[-1] == "i"


def test_record_writes_the_public_per_finger_csv(make_device, tmp_path, capsys):
    device = make_device()
    cal = _saved_calibrations(tmp_path)
    out_dir = tmp_path / "rec"
    rc = main(
        [
            "coinft",
            "record",
            "--port",
            device.port,
            "--output",
            str(out_dir),
            "--duration",
            "0.6",
            "--tare-samples",
            "40",
            "--left-calibration",
            str(cal["left"]),
            "--right-calibration",
            str(cal["right"]),
        ]
    )
    assert rc == 0, capsys.readouterr().err
    meta = json.loads((out_dir / "coinft_meta.json").read_text())
    for i, finger in enumerate(("left", "right")):
        path = finger_csv_path(out_dir, finger)
        with path.open() as handle:
            assert next(csv.reader(handle)) == list(CSV_COLUMNS)
        data = read_finger_csv(path)
        n = len(data["timestamp"])
        assert 150 < n < 300  # 0.6 s at 360 Hz
        assert np.all(np.diff(data["timestamp"]) > 0)
        # The columns are consistent: the wrench is the calibration of the tared counts ...
        expected = load_calibration(cal[finger]).calibrate(data["counts"])
        np.testing.assert_allclose(data["wrench"], expected, rtol=1e-4, atol=1e-4)
        # ... and the tared counts plus the recorded tare are raw device counts.
        raw = data["counts"] + np.asarray(meta["tare"][finger])
        sent = np.stack([f[i] for f in device.intact_frames()]).astype(float)
        assert np.all(np.min(np.abs(sent[:, None, 0] - raw[None, :, 0]), axis=0) < 0.05)
    assert meta["summary"]["samples"] == n and meta["summary"]["error"] is None
    assert "wrote" in capsys.readouterr().out


def test_record_keeps_rows_when_the_device_drops_out(make_device, tmp_path, capsys):
    device = make_device(hangup_after_frames=200)
    out_dir = tmp_path / "rec"
    rc = main(["coinft", "record", "--port", device.port, "--output", str(out_dir), "--duration", "5", "--tare-samples", "40"])
    err = capsys.readouterr().err
    assert rc == 1
    assert "recording ended early" in err and "disconnected" in err
    data = read_finger_csv(finger_csv_path(out_dir, "left"))
    assert len(data["timestamp"]) >= 140  # 200 sent, 40 for the tare, a few lost at the ends
    assert np.all(np.isnan(data["wrench"]))  # no calibration given: wrench cells stay empty
    assert json.loads((out_dir / "coinft_meta.json").read_text())["summary"]["error"]


def test_record_refuses_a_folder_that_holds_a_recording_before_the_tare(make_device, tmp_path, capsys):
    device = make_device()
    out_dir = tmp_path / "rec"
    args = ["coinft", "record", "--port", device.port, "--output", str(out_dir), "--duration", "0.3", "--tare-samples", "40"]
    assert main(args) == 0
    before = {path.name: path.read_bytes() for path in out_dir.iterdir()}
    capsys.readouterr()
    assert main(args) == 2
    captured = capsys.readouterr()
    assert "already holds a recording (coinft_left.csv, coinft_right.csv, coinft_meta.json)" in captured.err
    assert "taring" not in captured.out  # refused before the user was asked to keep the fingers unloaded
    assert {path.name: path.read_bytes() for path in out_dir.iterdir()} == before


def test_bad_port_and_bad_calibration_give_one_line(tmp_path, capsys):
    assert main(["coinft", "stream", "--port", "/dev/no-such-coinft", "--duration", "0.1"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: cannot open CoinFT port /dev/no-such-coinft") and "\n" not in err
    (tmp_path / "x_norm.json").write_text(json.dumps({"mu_x": [0] * 11, "sd_x": [1] * 12, "mu_y": [0] * 6, "sd_y": [1] * 6}))
    random_calibration(0).save_onnx(tmp_path / "x.onnx", tmp_path / "unused.json")
    (tmp_path / "unused.json").unlink()
    assert main(["coinft", "stream", "--port", "/dev/null", "--left-calibration", str(tmp_path / "x.onnx")]) == 2
    err = capsys.readouterr().err.strip()
    assert "'mu_x' must hold 12 values, got 11" in err and "\n" not in err


def _synthetic_csv(path, n: int, seed: int = 0):
    truth = random_calibration(seed)
    rng = np.random.default_rng(seed)
    counts = rng.normal(0, 500, size=(n, 12))
    wrench = truth.calibrate(counts)
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["timestamp", "Fx", "Fy", "Fz", "Tx", "Ty", "Tz", *COUNT_COLUMNS])  # Tx.. alias of Mx..
        for i in range(n):
            writer.writerow([f"{i / 360:.6f}", *wrench[i], *counts[i]])
    return counts, wrench


def test_calibrate_learns_a_known_mlp_and_reports_against_the_paper(tmp_path, capsys):
    counts, wrench = _synthetic_csv(tmp_path / "pairs.csv", n=3000)
    out_dir = tmp_path / "model"
    rc = main(["coinft", "calibrate", "--data", str(tmp_path / "pairs.csv"), "--output", str(out_dir), "--epochs", "4", "--onnx"])
    out = capsys.readouterr().out
    assert rc == 0
    for axis, paper in (("Fx", "0.18 N"), ("Fz", "0.58 N"), ("My", "231 mN·m")):
        row = next(line for line in out.splitlines() if line.startswith(axis))
        assert paper in row
    meta = json.loads((out_dir / "coinft_calibration.json").read_text())
    mse = np.array([meta["metadata"]["heldout_mse"][a] for a in ("Fx", "Fy", "Fz", "Mx", "My", "Mz")])
    held_out = slice(2400, None)  # the tail split
    ratio = mse / wrench[held_out].var(axis=0)  # 1.0 = no better than predicting the mean
    assert ratio.mean() < 0.45 and ratio.max() < 0.8, ratio
    # A random ReLU MLP is nonlinear: the trained MLP must beat the best linear map on held-out data.
    design = np.c_[counts[:2400], np.ones(2400)]
    linear = np.linalg.lstsq(design, wrench[:2400], rcond=None)[0]
    linear_mse = np.mean((np.c_[counts[held_out], np.ones(600)] @ linear - wrench[held_out]) ** 2, axis=0)
    assert np.all(mse < linear_mse), (mse, linear_mse)
    loaded = load_calibration(out_dir)
    np.testing.assert_allclose(np.mean((loaded.calibrate(counts[held_out]) - wrench[held_out]) ** 2, axis=0), mse, rtol=1e-4)
    onnx_loaded = load_calibration(out_dir / "coinft_calibration.onnx")
    np.testing.assert_allclose(onnx_loaded.calibrate(counts[:50]), loaded.calibrate(counts[:50]), atol=1e-6)
    assert (out_dir / "pred_vs_ref.png").stat().st_size > 10_000


def test_calibrate_names_missing_columns(tmp_path, capsys):
    (tmp_path / "bad.csv").write_text("timestamp,Fx,Fy\n0,1,2\n")
    assert main(["coinft", "calibrate", "--data", str(tmp_path / "bad.csv"), "--output", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "lacks columns c1" in err and "Fx, Fy, Fz, Mx, My, Mz" in err
