"""Train a CoinFT calibration from paired tared counts and reference wrenches (SPEC 2 recipe)."""

from __future__ import annotations

import csv
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from lerobot_umift.sensors.coinft.calibration import (
    COUNT_COLUMNS,
    LAYER_SIZES,
    WRENCH_AXES,
    CoinFTCalibration,
    CoinFTCalibrationError,
    NormalisationStats,
)
from lerobot_umift.sensors.coinft.framing import CHANNELS_PER_SENSOR
from lerobot_umift.sensors.coinft.mlp import CoinFTMLP

# Some tools write torques as Tx/Ty/Tz; they mean the same axes as Mx/My/Mz.
_AXIS_ALIASES = {"tx": "mx", "ty": "my", "tz": "mz"}

# SPEC 2: the paper's accuracy of the calibrated finger on unseen data, as the paper prints it
# (it calls these MSE while quoting N and mN·m). Value, unit.
PAPER_ACCURACY: dict[str, tuple[float, str]] = {
    "Fx": (0.18, "N"),
    "Fy": (0.15, "N"),
    "Fz": (0.58, "N"),
    "Mx": (159.0, "mN·m"),
    "My": (231.0, "mN·m"),
    "Mz": (17.0, "mN·m"),
}


@dataclass
class CalibrationTrainingConfig:
    """Training recipe of the calibration MLP; defaults are the public recipe (SPEC 2).

    Args:
        epochs: passes over the training split (public: 30).
        batch_size: samples per Adam step (public: 32).
        lr: Adam learning rate (public: 1e-3).
        weight_decay: Adam weight decay (public: 1e-4).
        val_fraction: share of the samples held out for the reported MSE.
        split: ``"tail"`` holds out the last samples in file order (unseen data, as the paper
            evaluates; neighbouring samples of a time series are nearly identical, so a random
            split flatters the model), ``"random"`` holds out a random subset.
        seed: seed of the weight initialisation, the split and the batch order.
        layer_sizes: the MLP widths (SPEC 2).
    """

    epochs: int = 30
    batch_size: int = 32
    lr: float = 1e-3
    weight_decay: float = 1e-4
    val_fraction: float = 0.2
    split: str = "tail"
    seed: int = 0
    layer_sizes: tuple[int, ...] = LAYER_SIZES

    def __post_init__(self) -> None:
        if self.epochs < 1:
            raise ValueError(f"epochs must be >= 1, got {self.epochs}")
        if self.batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {self.batch_size}")
        if not self.lr > 0:
            raise ValueError(f"lr must be positive, got {self.lr}")
        if self.weight_decay < 0:
            raise ValueError(f"weight_decay must be >= 0, got {self.weight_decay}")
        if not 0 < self.val_fraction < 1:
            raise ValueError(f"val_fraction must lie in (0, 1), got {self.val_fraction}")
        if self.split not in ("tail", "random"):
            raise ValueError(f"split must be 'tail' or 'random', got {self.split!r}")
        self.layer_sizes = tuple(int(s) for s in self.layer_sizes)
        if self.layer_sizes[0] != CHANNELS_PER_SENSOR or self.layer_sizes[-1] != len(WRENCH_AXES):
            raise ValueError(f"layer_sizes must map 12 counts to 6 wrench axes, got {self.layer_sizes}")


@dataclass
class TrainingReport:
    """What training measured: held-out per-axis MSE (N², (N·m)²) and the data behind the plot."""

    mse: np.ndarray
    n_train: int
    n_val: int
    epochs: int
    train_loss: list[float]
    val_prediction: np.ndarray
    val_reference: np.ndarray
    seconds: float

    @property
    def rmse(self) -> np.ndarray:
        """Held-out per-axis root mean squared error, in N and N·m."""
        return np.sqrt(self.mse)

    def table(self) -> str:
        """Per-axis held-out error next to the paper's figures (SPEC 2), as printable text."""
        lines = [
            f"held-out split: {self.n_val} samples (trained on {self.n_train}, {self.epochs} epochs, {self.seconds:.1f} s)",
            f"{'axis':<5}{'MSE':>14}{'RMSE':>14}{'paper (as printed)':>22}",
        ]
        for i, axis in enumerate(WRENCH_AXES):
            paper, unit = PAPER_ACCURACY[axis]
            if axis.startswith("F"):
                mse, rmse = f"{self.mse[i]:.4g} N²", f"{self.rmse[i]:.4g} N"
            else:
                mse, rmse = f"{self.mse[i] * 1e6:.4g} mN²m²", f"{self.rmse[i] * 1e3:.4g} mN·m"
            lines.append(f"{axis:<5}{mse:>14}{rmse:>14}{f'{paper:g} {unit}':>22}")
        return "\n".join(lines)


def _normalise_header(name: str) -> str:
    key = name.strip().lower()
    return _AXIS_ALIASES.get(key, key)


def read_training_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Tared counts (N, 12) and reference wrenches (N, 6) from a CSV with columns C1..C12 and Fx..Mz."""
    path = Path(path)
    try:
        handle = path.open(newline="")
    except FileNotFoundError:
        raise CoinFTCalibrationError(f"training data {path} does not exist") from None
    with handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if header is None:
            raise CoinFTCalibrationError(f"{path} is empty: it needs a header with C1..C12 and Fx, Fy, Fz, Mx, My, Mz")
        index = {_normalise_header(h): i for i, h in enumerate(header)}
        wanted = [c.lower() for c in COUNT_COLUMNS] + [a.lower() for a in WRENCH_AXES]
        missing = [w for w in wanted if w not in index]
        if missing:
            raise CoinFTCalibrationError(
                f"{path} lacks columns {', '.join(missing)}: a calibration CSV holds the tared counts C1..C12 and the "
                "reference wrench Fx, Fy, Fz, Mx, My, Mz (N, N·m), one row per sample"
            )
        columns = [index[w] for w in wanted]
        rows = []
        for line_no, row in enumerate(reader, start=2):
            if not row:
                continue
            try:
                rows.append([float(row[c]) for c in columns])
            except (ValueError, IndexError):
                raise CoinFTCalibrationError(f"{path} line {line_no}: non-numeric or missing value") from None
    data = np.asarray(rows, dtype=np.float64).reshape(-1, len(wanted))
    data = data[np.all(np.isfinite(data), axis=1)]
    if len(data) < 10:
        raise CoinFTCalibrationError(f"{path} holds {len(data)} complete rows; a calibration needs thousands of samples")
    return data[:, :CHANNELS_PER_SENSOR], data[:, CHANNELS_PER_SENSOR:]


def _split(n: int, config: CalibrationTrainingConfig, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    n_val = max(1, round(n * config.val_fraction))
    order = np.arange(n) if config.split == "tail" else rng.permutation(n)
    return order[: n - n_val], order[n - n_val :]


def train_calibration(
    counts_tared: np.ndarray, wrench: np.ndarray, config: CalibrationTrainingConfig | None = None, log=None
) -> tuple[CoinFTCalibration, TrainingReport]:
    """Fit the SPEC 2 MLP (MSE on z-scored targets, Adam) and measure it on a held-out split."""
    config = config or CalibrationTrainingConfig()
    counts_tared, wrench = np.asarray(counts_tared, np.float64), np.asarray(wrench, np.float64)
    if counts_tared.ndim != 2 or counts_tared.shape[1] != CHANNELS_PER_SENSOR or wrench.shape != (len(counts_tared), 6):
        raise ValueError(f"need counts (N, 12) and wrench (N, 6), got {counts_tared.shape} and {wrench.shape}")
    started = time.perf_counter()
    rng = np.random.default_rng(config.seed)
    train_idx, val_idx = _split(len(counts_tared), config, rng)
    stats = NormalisationStats.fit(counts_tared[train_idx], wrench[train_idx])
    x = torch.from_numpy(((counts_tared - stats.mu_x) / stats.sd_x).astype(np.float32))
    y = torch.from_numpy(((wrench - stats.mu_y) / stats.sd_y).astype(np.float32))
    torch.manual_seed(config.seed)
    model = CoinFTMLP(config.layer_sizes)
    optimiser = torch.optim.Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    x_train, y_train = x[train_idx], y[train_idx]
    generator = torch.Generator().manual_seed(config.seed)
    history = []
    for epoch in range(config.epochs):
        model.train()
        order = torch.randperm(len(x_train), generator=generator)
        total, count = 0.0, 0
        for start in range(0, len(order), config.batch_size):
            batch = order[start : start + config.batch_size]
            loss = torch.nn.functional.mse_loss(model(x_train[batch]), y_train[batch])
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            total += loss.item() * len(batch)
            count += len(batch)
        history.append(total / count)
        if log is not None:
            log(f"epoch {epoch + 1}/{config.epochs}: train loss {history[-1]:.4g} (normalised)")
    calibration = CoinFTCalibration.from_module(model, stats)
    prediction = calibration.calibrate(counts_tared[val_idx])
    reference = wrench[val_idx]
    mse = np.mean((prediction - reference) ** 2, axis=0)
    report = TrainingReport(
        mse=mse,
        n_train=len(train_idx),
        n_val=len(val_idx),
        epochs=config.epochs,
        train_loss=history,
        val_prediction=prediction,
        val_reference=reference,
        seconds=time.perf_counter() - started,
    )
    calibration.metadata = {
        "trained": {
            "epochs": config.epochs,
            "batch_size": config.batch_size,
            "lr": config.lr,
            "weight_decay": config.weight_decay,
            "split": config.split,
            "val_fraction": config.val_fraction,
            "seed": config.seed,
            "n_train": report.n_train,
            "n_val": report.n_val,
        },
        "heldout_mse": dict(zip(WRENCH_AXES, mse.tolist())),
    }
    return calibration, report


def plot_predicted_vs_reference(report: TrainingReport, path: str | Path, axes: Sequence[str] = WRENCH_AXES) -> Path:
    """Save a 2x3 scatter of predicted vs reference wrench on the held-out split (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    fig, grid = plt.subplots(2, 3, figsize=(12, 7.5))
    for i, (axis, ax) in enumerate(zip(axes, grid.reshape(-1))):
        ref, pred = report.val_reference[:, i], report.val_prediction[:, i]
        lo, hi = float(min(ref.min(), pred.min())), float(max(ref.max(), pred.max()))
        ax.plot([lo, hi], [lo, hi], color="0.6", linewidth=1)
        ax.scatter(ref, pred, s=3, alpha=0.4)
        unit = "N" if axis.startswith("F") else "N·m"
        ax.set_title(f"{axis}: RMSE {report.rmse[i]:.3g} {unit}")
        ax.set_xlabel(f"reference ({unit})")
        ax.set_ylabel(f"predicted ({unit})")
    fig.suptitle(f"CoinFT calibration, held-out split ({report.n_val} samples)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
