"""``umift coinft``: stream live wrenches, record per-finger CSVs, train a calibration, emulate a device."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from lerobot_umift.sensors.coinft.errors import CoinFTError
from lerobot_umift.sensors.coinft.framing import Framing
from lerobot_umift.sensors.coinft.processing import TARE_SAMPLES, TARE_SKIP_SAMPLES

HELP = "CoinFT force/torque sensors: stream, record, calibrate"


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``umift coinft {stream,record,emulate,calibrate}``."""
    parser = subparsers.add_parser("coinft", help=HELP, description=HELP)
    commands = parser.add_subparsers(dest="coinft_command", metavar="ACTION", required=True)

    stream = commands.add_parser("stream", help="print live wrenches, rate and dropped frames")
    _add_port_arguments(stream)
    stream.add_argument("--duration", type=float, default=None, help="stop after this many seconds (default: until Ctrl-C)")
    stream.add_argument("--print-hz", type=float, default=5.0, help="lines printed per second")
    stream.set_defaults(func=run_stream)

    rec = commands.add_parser("record", help="record the public per-finger CSV format (timestamp, Fx..Mz, C1..C12)")
    _add_port_arguments(rec)
    rec.add_argument("--output", required=True, help="folder for coinft_<finger>.csv and coinft_meta.json")
    rec.add_argument("--duration", type=float, required=True, help="seconds to record (after the tare)")
    rec.set_defaults(func=run_record)

    emu = commands.add_parser(
        "emulate", help="run an emulated CoinFT bridge on a pseudo-terminal (try the tools without hardware)"
    )
    emu.add_argument("--framing", choices=[f.value for f in Framing], default=Framing.DUAL.value, help="wire format to emit")
    emu.add_argument("--rate-hz", type=float, default=360.0, help="frame rate while streaming (SPEC 2: about 360 Hz)")
    emu.add_argument("--garbage-every", type=int, default=0, help="inject random bytes after every N-th frame (0 = never)")
    emu.add_argument("--duration", type=float, default=None, help="stop after this many seconds (default: until Ctrl-C)")
    emu.set_defaults(func=run_emulate)

    cal = commands.add_parser("calibrate", help="train the calibration MLP from paired counts and reference F/T")
    cal.add_argument("--data", required=True, help="CSV with tared counts C1..C12 and reference Fx, Fy, Fz, Mx, My, Mz")
    cal.add_argument("--output", required=True, help="folder for coinft_calibration.{safetensors,json} and the plot")
    cal.add_argument("--epochs", type=int, default=30, help="training epochs (SPEC 2: 30)")
    cal.add_argument("--batch-size", type=int, default=32, help="batch size (SPEC 2: 32)")
    cal.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate (SPEC 2: 1e-3)")
    cal.add_argument("--weight-decay", type=float, default=1e-4, help="Adam weight decay (SPEC 2: 1e-4)")
    cal.add_argument("--val-fraction", type=float, default=0.2, help="share of samples held out for the reported MSE")
    cal.add_argument(
        "--split", choices=("tail", "random"), default="tail", help="hold out the last samples (default) or a random subset"
    )
    cal.add_argument("--seed", type=int, default=0)
    cal.add_argument("--onnx", action="store_true", help="also export the public ONNX + statistics JSON pair")
    cal.set_defaults(func=run_calibrate)


def _add_port_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--port", required=True, help="serial device of the CoinFT bridge, e.g. /dev/ttyACM0")
    parser.add_argument(
        "--framing",
        choices=[f.value for f in Framing],
        default=Framing.DUAL.value,
        help="wire format (default: dual, the Teensy bridge)",
    )
    parser.add_argument("--finger", choices=("left", "right"), default="left", help="which finger a one-sensor port carries")
    parser.add_argument(
        "--left-calibration", default=None, help="left calibration: .onnx (+ its JSON), coinft_calibration.json, or a folder"
    )
    parser.add_argument("--right-calibration", default=None, help="right calibration (same forms)")
    parser.add_argument(
        "--tare-samples", type=int, default=TARE_SAMPLES, help="samples at rest for the tare (SPEC 2: 1000; 0 = no tare)"
    )
    parser.add_argument(
        "--tare-skip-samples", type=int, default=TARE_SKIP_SAMPLES, help="leading tare samples ignored (SPEC 2: 10)"
    )
    parser.add_argument("--moving-average", type=int, default=1, help="moving-average window in samples (1 = off; public: 10)")
    parser.add_argument("--no-start", action="store_true", help="do not send 's'/'i' (the device streams on its own)")
    parser.add_argument(
        "--buffer-samples", type=int, default=None, help="reader ring buffer in samples (default: 10 s at 360 Hz)"
    )


def _make_reader(args: argparse.Namespace):
    from lerobot_umift.sensors.coinft.reader import CoinFTReader, CoinFTReaderConfig

    framing = Framing(args.framing)
    fingers = ("left", "right") if framing.sensors == 2 else (args.finger,)
    config = CoinFTReaderConfig(
        port=args.port,
        framing=framing.value,
        fingers=fingers,
        left_calibration=args.left_calibration,
        right_calibration=args.right_calibration,
        tare_samples=args.tare_samples,
        tare_skip_samples=args.tare_skip_samples,
        moving_average_samples=args.moving_average,
        send_start=not args.no_start,
        **({} if args.buffer_samples is None else {"buffer_samples": args.buffer_samples}),
    )
    return CoinFTReader(config)


def _start_and_tare(reader, rate_hz: float) -> None:
    reader.start()
    n = reader.config.tare_samples
    if n:
        print(f"taring on {n} samples (~{n / rate_hz:.1f} s): keep the fingers unloaded", flush=True)
        if not reader.wait_tared(timeout_s=n / rate_hz * 3 + 1.0):
            raise CoinFTError(
                f"CoinFT on {reader.config.port}: the tare did not complete ({reader.sample_count} samples arrived)"
            )


def _format_wrench(w: np.ndarray) -> str:
    if np.all(np.isnan(w)):
        return "(uncalibrated)"
    return " ".join(f"{v:+7.2f}" for v in w[:3]) + " N " + " ".join(f"{v:+6.3f}" for v in w[3:]) + " Nm"


def run_stream(args: argparse.Namespace) -> int:
    """Print live wrenches until ``--duration`` elapses or Ctrl-C."""
    try:
        reader = _make_reader(args)
    except (CoinFTError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        _start_and_tare(reader, reader.config.sample_rate_hz)
        started = time.monotonic()
        period = 1.0 / args.print_hz
        while args.duration is None or time.monotonic() - started < args.duration:
            time.sleep(period)
            samples = reader.read_new()
            stats = reader.stats()
            parts = [f"{time.monotonic() - started:6.2f} s", f"{stats.rate_hz:6.1f} Hz", f"dropped {stats.dropped_frames}"]
            if len(samples):
                for finger in samples.fingers:
                    tag = finger[0].upper()
                    wrench = samples.wrench_of(finger)[-1]
                    if np.all(np.isnan(wrench)):
                        parts.append(f"{tag} |C| max {np.nanmax(np.abs(samples.counts_of(finger)[-1])):.0f} (uncalibrated)")
                    else:
                        parts.append(f"{tag} {_format_wrench(wrench)}")
            print("  ".join(parts), flush=True)
    except CoinFTError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        pass
    finally:
        reader.stop()
    return 0


def run_record(args: argparse.Namespace) -> int:
    """Record ``--duration`` seconds into ``--output``; a dropout keeps what was recorded and exits 1."""
    from lerobot_umift.sensors.coinft.recording import record, refuse_earlier_recording

    try:
        refuse_earlier_recording(args.output)  # before the tare, not after it
        reader = _make_reader(args)
    except (CoinFTError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        _start_and_tare(reader, reader.config.sample_rate_hz)
        print(f"recording {args.duration:g} s to {args.output}", flush=True)
        summary = record(reader, args.output, args.duration)
    except CoinFTError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as interrupt:
        print(f"{interrupt or 'interrupted before the recording started'}", file=sys.stderr)
        return 130
    finally:
        reader.stop()
    print(
        f"wrote {summary.samples} samples per finger ({summary.rate_hz:.1f} Hz, {summary.dropped_frames} dropped frames) "
        f"to {Path(summary.directory) / 'coinft_<finger>.csv'}"
    )
    if summary.missed_samples:
        print(f"error: recording incomplete, {summary.samples} samples kept: {summary.error}", file=sys.stderr)
        return 1
    if summary.error:
        print(f"error: recording ended early, {summary.samples} samples kept: {summary.error}", file=sys.stderr)
        return 1
    return 0


def run_calibrate(args: argparse.Namespace) -> int:
    """Train a calibration from ``--data``, print held-out MSE next to the paper, save model and plot."""
    from lerobot_umift.sensors.coinft.training import (
        CalibrationTrainingConfig,
        plot_predicted_vs_reference,
        read_training_csv,
        train_calibration,
    )

    try:
        config = CalibrationTrainingConfig(
            epochs=args.epochs,
            batch_size=args.batch_size,
            lr=args.lr,
            weight_decay=args.weight_decay,
            val_fraction=args.val_fraction,
            split=args.split,
            seed=args.seed,
        )
        counts, wrench = read_training_csv(args.data)
    except (CoinFTError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"training on {args.data}: {len(counts)} samples, {config.epochs} epochs, batch {config.batch_size}", flush=True)
    calibration, report = train_calibration(counts, wrench, config)
    output = Path(args.output)
    json_path = calibration.save(output)
    plot_path = plot_predicted_vs_reference(report, output / "pred_vs_ref.png")
    print(report.table())
    print(f"saved {json_path} (+ .safetensors) and {plot_path}")
    if args.onnx:
        calibration.save_onnx(output / "coinft_calibration.onnx", output / "coinft_calibration_norm.json")
        print(f"exported {output / 'coinft_calibration.onnx'} and {output / 'coinft_calibration_norm.json'} (public format)")
    return 0


def run_emulate(args: argparse.Namespace) -> int:
    """Serve an emulated CoinFT on a pty and print its port until ``--duration`` or Ctrl-C."""
    from lerobot_umift.sensors.coinft.emulator import EmulatedCoinFT

    device = EmulatedCoinFT(framing=args.framing, rate_hz=args.rate_hz, garbage_every=args.garbage_every).start()
    print(f"emulated CoinFT ({args.framing}, {args.rate_hz:g} Hz) on {device.port}", flush=True)
    print(f"try: umift coinft stream --port {device.port} --tare-samples 100", flush=True)
    started = time.monotonic()
    try:
        while args.duration is None or time.monotonic() - started < args.duration:
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        device.close()
    print(f"sent {len(device.sent_frames)} frames; commands received: {''.join(device.commands) or 'none'}")
    return 0
