"""The ``umift`` command: one entry point, one module per subcommand.

Each subcommand lives in the module that owns its feature and exposes
``register(subparsers) -> None`` (adds its parser and sets ``func`` on it). Modules are imported
only when listed here, so ``umift --help`` stays fast and a heavy dependency (torch, MuJoCo)
loads only for the subcommand that needs it.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

# (subcommand name, module that registers it, one-line help). Keep sorted by name.
SUBCOMMANDS: tuple[tuple[str, str, str], ...] = (
    ("coinft", "lerobot_umift.sensors.coinft.cli", "CoinFT force/torque sensors: stream, record, calibrate"),
    ("control-demo", "lerobot_umift.control.demo", "push a simulated point mass into a wall at low and high stiffness"),
    ("convert", "lerobot_umift.data.convert_cli", "convert raw UMI-FT sessions or a public zarr replay buffer into a LeRobotDataset"),
    ("demo", "lerobot_umift.demo", "the simulated record -> label -> train -> eval pipeline on a CPU (make demo)"),
    ("deploy", "lerobot_robot_umift.deploy", "run a trained policy on the umi_ft robot (sim or real), LeRobot-style flags"),
    ("label", "lerobot_umift.labels.cli", "compute ACP labels and write a labelled LeRobotDataset (SPEC 5)"),
    ("plot-episode", "lerobot_umift.data.plot", "plot an episode's finger wrenches, grasp force, width and RGB thumbnails (PNG)"),
    ("probe-encoder", "lerobot_umift.evaluation.readout", "can a linear readout of a checkpoint's encoders tell where its demonstrations go next?"),
    ("probe-policy", "lerobot_umift.evaluation.probe", "fit and input sensitivity of an acp_umift checkpoint on its training frames"),
    ("probe-release", "lerobot_umift.evaluation.release", "which input makes a policy let go of a held object in a rollout"),
    ("report", "lerobot_umift.evaluation.report", "paper-layout tables, bar chart and force plots from lerobot-eval outputs"),
    ("rollout", "lerobot_umift.evaluation.rollout", "roll a checkpoint in a sim task: how each episode ended, a force trace"),
    ("sim-discrimination", "lerobot_umift.sim.discrimination", "skewer/bulb expert vs position-only grasp and stiff control: rates side by side"),
    ("sim-expert", "lerobot_umift.sim.expert_cli", "roll the scripted expert on a simulated task, print its success rate, write an mp4"),
    ("sim-record", "lerobot_umift.data.sim_record", "record scripted-expert demonstrations in simulation as a LeRobotDataset"),
    ("wsg50", "lerobot_umift.hardware.cli", "WSG50 gripper: status, home, move, grasp, release, or a fake gripper server"),
)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """Build the ``umift`` parser, importing only the module of subcommand ``only`` (if any)."""
    parser = argparse.ArgumentParser(prog="umift", description="UMI-FT tools: sensing, control, simulation, data.")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module_name, one_line_help in SUBCOMMANDS:
        if name != only:
            subparsers.add_parser(name, help=one_line_help)
            continue
        importlib.import_module(module_name).register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``umift``; returns the process exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    known = {name for name, _, _ in SUBCOMMANDS}
    only = argv[0] if argv and argv[0] in known else None
    parser = build_parser(only=only)
    # A subcommand that forwards LeRobot-style flags (``--robot.type=...``) sets ``passthrough`` and
    # receives them untouched in ``args.flags``; every other subcommand rejects unknown flags.
    args, extra = parser.parse_known_args(argv)
    if getattr(args, "passthrough", False):
        args.flags = list(getattr(args, "flags", None) or []) + extra
    elif extra:
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 0
    result = args.func(args)
    return int(result or 0)


if __name__ == "__main__":
    raise SystemExit(main())
