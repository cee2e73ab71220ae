"""CoinFT calibration: tared capacitance counts -> wrench, with the public ONNX pair and our format.

The model (SPEC 2) is an MLP 12 -> 128 -> 64 -> 36 -> 24 -> 12 -> 6 with ReLU on every hidden
layer, wrapped in z-score normalisation:
``x = (counts_tared - mu_x) / sd_x;  wrench = mlp(x) * sd_y + mu_y`` -> ``[Fx, Fy, Fz, Mx, My, Mz]``.

Two file formats are read:

- the public pair: an ONNX graph of the MLP (``MatMul`` weights stored (in, out), or ``Gemm``)
  and a JSON with ``mu_x, sd_x, mu_y, sd_y`` (the real ones live in ``shared/data/coinft/``);
- ours, for models we train: ``coinft_calibration.safetensors`` (torch ``Linear`` weights)
  next to ``coinft_calibration.json`` (format tag, layer sizes, the statistics, metrics).

:meth:`CoinFTCalibration.calibrate` is the batched numpy path used by the reader thread (no
torch call per sample); :meth:`CoinFTCalibration.to_module` gives the same network as a torch
module for training and export. Both agree with onnxruntime to 1e-5 N / N·m on the real files. torch loads only for
:meth:`CoinFTCalibration.to_module` and training, so a recorder never pays its import time.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from lerobot_umift.sensors.coinft.errors import CoinFTCalibrationError
from lerobot_umift.sensors.coinft.framing import CHANNELS_PER_SENSOR

LAYER_SIZES: tuple[int, ...] = (12, 128, 64, 36, 24, 12, 6)  # SPEC 2
WRENCH_AXES: tuple[str, ...] = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")
WRENCH_DIM = len(WRENCH_AXES)
# the tared capacitance counts' column names in CSVs (the calibration's input)
COUNT_COLUMNS: tuple[str, ...] = tuple(f"C{i}" for i in range(1, CHANNELS_PER_SENSOR + 1))

if TYPE_CHECKING:
    from lerobot_umift.sensors.coinft.mlp import CoinFTMLP
OUR_FORMAT = "umift-coinft-calibration"
OUR_STEM = "coinft_calibration"


@dataclass(frozen=True)
class NormalisationStats:
    """Z-score statistics of a calibration: inputs in tared counts, outputs in N and N·m."""

    mu_x: np.ndarray
    sd_x: np.ndarray
    mu_y: np.ndarray
    sd_y: np.ndarray

    def __post_init__(self) -> None:
        for name, size in (
            ("mu_x", CHANNELS_PER_SENSOR),
            ("sd_x", CHANNELS_PER_SENSOR),
            ("mu_y", WRENCH_DIM),
            ("sd_y", WRENCH_DIM),
        ):
            value = np.asarray(getattr(self, name), dtype=np.float64).reshape(-1)
            if value.shape != (size,):
                raise CoinFTCalibrationError(
                    f"calibration statistic '{name}' must hold {size} values, got {value.size}: "
                    "is this a CoinFT calibration (12 channels -> 6 wrench axes)?"
                )
            if not np.all(np.isfinite(value)):
                raise CoinFTCalibrationError(f"calibration statistic '{name}' contains NaN or inf")
            if name.startswith("sd") and np.any(value <= 0):
                raise CoinFTCalibrationError(f"calibration statistic '{name}' must be positive, got {value.tolist()}")
            object.__setattr__(self, name, value)

    @classmethod
    def from_dict(cls, data: dict, source: str = "statistics") -> NormalisationStats:
        """Build from a dict with ``mu_x, sd_x, mu_y, sd_y`` (the public JSON layout)."""
        missing = [k for k in ("mu_x", "sd_x", "mu_y", "sd_y") if k not in data]
        if missing:
            raise CoinFTCalibrationError(
                f"{source} lacks {', '.join(missing)}: a CoinFT statistics JSON holds mu_x, sd_x, mu_y, sd_y"
            )
        return cls(*(np.asarray(data[k], dtype=np.float64) for k in ("mu_x", "sd_x", "mu_y", "sd_y")))

    @classmethod
    def fit(cls, counts_tared: np.ndarray, wrench: np.ndarray) -> NormalisationStats:
        """Statistics of a training set (population std, floored so a constant column cannot divide by 0)."""
        x, y = np.asarray(counts_tared, np.float64), np.asarray(wrench, np.float64)
        floor = 1e-6
        return cls(x.mean(0), np.maximum(x.std(0), floor), y.mean(0), np.maximum(y.std(0), floor))

    def to_dict(self) -> dict[str, list[float]]:
        """The public JSON layout."""
        return {k: getattr(self, k).tolist() for k in ("mu_x", "sd_x", "mu_y", "sd_y")}


def _flush_subnormals(w: np.ndarray) -> np.ndarray:
    """Zero the subnormal entries of a float32 array.

    The public weights hold hundreds of subnormal values (below 1.2e-38, left by weight decay);
    CPUs handle those in microcode about 100 times slower, which made one batch 20x slower. Their
    contribution to a wrench is below 1e-30 N, so zeroing them changes no output digit.
    """
    out = w.copy()
    out[np.abs(out) < np.finfo(np.float32).tiny] = 0.0
    return out


@dataclass
class CoinFTCalibration:
    """One sensor's calibration: MLP weights (each (in, out)) and biases plus the z-score statistics."""

    weights: list[np.ndarray]
    biases: list[np.ndarray]
    stats: NormalisationStats
    source: str = "memory"
    metadata: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if len(self.weights) != len(self.biases) or not self.weights:
            raise CoinFTCalibrationError(
                f"{self.source}: need one bias per weight matrix, got {len(self.weights)} and {len(self.biases)}"
            )
        self.weights = [_flush_subnormals(np.asarray(w, np.float32)) for w in self.weights]
        self.biases = [np.asarray(b, np.float32).reshape(-1) for b in self.biases]
        if any(w.ndim != 2 for w in self.weights):
            raise CoinFTCalibrationError(
                f"{self.source}: every layer weight must be a matrix, got shapes {[w.shape for w in self.weights]}"
            )
        sizes = [self.weights[0].shape[0]]
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            if w.shape[0] != sizes[-1] or b.shape != (w.shape[1],):
                raise CoinFTCalibrationError(
                    f"{self.source}: layer {i} has weight {w.shape} and bias {b.shape}, which do not chain "
                    f"from {sizes[-1]} inputs: the file is not a plain MLP"
                )
            sizes.append(w.shape[1])
        if sizes[0] != CHANNELS_PER_SENSOR or sizes[-1] != WRENCH_DIM:
            raise CoinFTCalibrationError(
                f"{self.source}: the network maps {sizes[0]} inputs to {sizes[-1]} outputs; a CoinFT calibration "
                f"maps {CHANNELS_PER_SENSOR} capacitance channels to {WRENCH_DIM} wrench axes (use the file made for this sensor)"
            )
        self.layer_sizes = tuple(int(s) for s in sizes)

    # ---------------------------------------------------------------- inference
    def calibrate(self, counts_tared: np.ndarray) -> np.ndarray:
        """Wrenches ``(..., 6)`` [Fx, Fy, Fz, Mx, My, Mz] in N and N·m from tared counts ``(..., 12)``."""
        counts = np.asarray(counts_tared, dtype=np.float64)
        if counts.shape[-1:] != (CHANNELS_PER_SENSOR,):
            raise ValueError(f"counts_tared must end with {CHANNELS_PER_SENSOR} channels, got shape {counts.shape}")
        lead = counts.shape[:-1]
        # float32 through the MLP, as the ONNX graph runs; normalisation in float64.
        x = ((counts.reshape(-1, CHANNELS_PER_SENSOR) - self.stats.mu_x) / self.stats.sd_x).astype(np.float32)
        for w, b in zip(self.weights[:-1], self.biases[:-1]):
            x = np.maximum(x @ w + b, 0.0, dtype=np.float32)
        y = (x @ self.weights[-1] + self.biases[-1]).astype(np.float64)
        return (y * self.stats.sd_y + self.stats.mu_y).reshape(*lead, WRENCH_DIM)

    # ---------------------------------------------------------------- torch
    def to_module(self) -> CoinFTMLP:
        """A torch :class:`CoinFTMLP` holding these weights."""
        import torch

        from lerobot_umift.sensors.coinft.mlp import CoinFTMLP

        module = CoinFTMLP(self.layer_sizes)
        with torch.no_grad():
            for layer, w, b in zip(module.layers, self.weights, self.biases):
                layer.weight.copy_(torch.from_numpy(w.T.copy()))
                layer.bias.copy_(torch.from_numpy(b.copy()))
        return module

    @classmethod
    def from_module(cls, module: CoinFTMLP, stats: NormalisationStats, metadata: dict | None = None) -> CoinFTCalibration:
        """Wrap a trained torch module and its statistics."""
        weights = [layer.weight.detach().cpu().numpy().T.copy() for layer in module.layers]
        biases = [layer.bias.detach().cpu().numpy().copy() for layer in module.layers]
        return cls(weights, biases, stats, source="trained module", metadata=dict(metadata or {}))

    # ---------------------------------------------------------------- our format
    def save(self, directory: str | Path) -> Path:
        """Write ``coinft_calibration.safetensors`` + ``.json`` into ``directory``; returns the JSON path."""
        from safetensors.numpy import save_file

        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        tensors = {}
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            tensors[f"layers.{i}.weight"] = np.ascontiguousarray(w.T)  # torch Linear layout (out, in)
            tensors[f"layers.{i}.bias"] = b
        save_file(tensors, str(directory / f"{OUR_STEM}.safetensors"))
        meta = {"format": OUR_FORMAT, "version": 1, "layer_sizes": list(self.layer_sizes), "axes": list(WRENCH_AXES)}
        meta.update(self.stats.to_dict())
        meta["metadata"] = self.metadata
        json_path = directory / f"{OUR_STEM}.json"
        json_path.write_text(json.dumps(meta, indent=2))
        return json_path

    def save_onnx(self, onnx_path: str | Path, stats_path: str | Path) -> None:
        """Export in the public format (ONNX MLP with MatMul/Add/Relu + statistics JSON)."""
        import onnx
        from onnx import TensorProto, helper, numpy_helper

        nodes, inits, previous = [], [], "input"
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            prefix = "output" if i == last else f"fc{i}"
            inits += [numpy_helper.from_array(w, f"{prefix}_MatMul_W"), numpy_helper.from_array(b, f"{prefix}_Add_B")]
            nodes.append(helper.make_node("MatMul", [previous, f"{prefix}_MatMul_W"], [f"{prefix}_MatMul"]))
            nodes.append(helper.make_node("Add", [f"{prefix}_MatMul", f"{prefix}_Add_B"], [f"{prefix}_Add"]))
            previous = f"{prefix}_Add"
            if i != last:
                nodes.append(helper.make_node("Relu", [previous], [f"relu{i}"]))
                previous = f"relu{i}"
        graph = helper.make_graph(
            nodes,
            "coinft_mlp",
            [helper.make_tensor_value_info("input", TensorProto.FLOAT, ["BatchSize", CHANNELS_PER_SENSOR])],
            [helper.make_tensor_value_info(previous, TensorProto.FLOAT, ["BatchSize", WRENCH_DIM])],
            inits,
        )
        model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
        model.ir_version = 8  # readable by onnxruntime releases of the last years
        onnx.checker.check_model(model)
        onnx.save(model, str(onnx_path))
        Path(stats_path).write_text(json.dumps(self.stats.to_dict(), indent=2))


# -------------------------------------------------------------------- loading
def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise CoinFTCalibrationError(f"calibration file {path} does not exist") from None
    except json.JSONDecodeError as exc:
        raise CoinFTCalibrationError(f"{path} is not valid JSON ({exc}): pass the calibration's statistics JSON") from None


def _load_ours(json_path: Path) -> CoinFTCalibration:
    from safetensors import SafetensorError
    from safetensors.numpy import load_file

    meta = _read_json(json_path)
    tensors_path = json_path.with_suffix(".safetensors")
    try:
        tensors = load_file(str(tensors_path))
    except (FileNotFoundError, SafetensorError, OSError) as exc:
        raise CoinFTCalibrationError(f"cannot read {tensors_path} ({exc}): it must sit next to {json_path.name}") from None
    n_layers = len(meta.get("layer_sizes", [])) - 1
    try:
        weights = [tensors[f"layers.{i}.weight"].T for i in range(n_layers)]
        biases = [tensors[f"layers.{i}.bias"] for i in range(n_layers)]
    except KeyError as exc:
        raise CoinFTCalibrationError(f"{tensors_path} lacks tensor {exc}: it does not match {json_path.name}") from None
    stats = NormalisationStats.from_dict(meta, source=str(json_path))
    return CoinFTCalibration(weights, biases, stats, source=str(json_path), metadata=meta.get("metadata", {}))


def _mlp_from_onnx(onnx_path: Path) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Weights (in, out) and biases of a plain MLP graph (MatMul+Add or Gemm, Relu between)."""
    import onnx
    from onnx import numpy_helper

    try:
        model = onnx.load(str(onnx_path))
    except FileNotFoundError:
        raise CoinFTCalibrationError(f"calibration file {onnx_path} does not exist") from None
    except Exception as exc:  # noqa: BLE001 - onnx raises protobuf DecodeError and others for a corrupt file
        raise CoinFTCalibrationError(f"{onnx_path} is not a readable ONNX model ({exc})") from None
    inits = {t.name: numpy_helper.to_array(t) for t in model.graph.initializer}
    weights: list[np.ndarray] = []
    biases: list[np.ndarray] = []
    relus_after: list[int] = []  # ReLUs that follow each layer (calibrate() applies one after every hidden layer)
    for node in model.graph.node:
        op = node.op_type
        if op == "Relu":
            if not weights or len(weights) != len(biases):
                raise CoinFTCalibrationError(f"{onnx_path}: Relu '{node.name}' does not follow a layer of a plain MLP")
            relus_after[len(weights) - 1] += 1
            continue
        if op in ("MatMul", "Gemm"):
            relus_after.append(0)
        if op == "MatMul":
            w = inits.get(node.input[1])
            if w is None or len(weights) != len(biases):
                raise CoinFTCalibrationError(f"{onnx_path}: MatMul '{node.name}' is not a layer of a plain MLP")
            weights.append(w)
        elif op == "Add":
            b = next((inits[name] for name in node.input if name in inits), None)
            if b is None or len(weights) != len(biases) + 1:
                raise CoinFTCalibrationError(f"{onnx_path}: Add '{node.name}' is not a layer bias of a plain MLP")
            biases.append(b)
        elif op == "Gemm":
            attrs = {a.name: onnx.helper.get_attribute_value(a) for a in node.attribute}
            if attrs.get("alpha", 1.0) != 1.0 or attrs.get("beta", 1.0) != 1.0 or attrs.get("transA", 0):
                raise CoinFTCalibrationError(f"{onnx_path}: Gemm '{node.name}' with scaling is not supported")
            w = inits[node.input[1]]
            weights.append(w.T if attrs.get("transB", 0) else w)
            biases.append(inits[node.input[2]] if len(node.input) > 2 else np.zeros(weights[-1].shape[1], np.float32))
        elif op != "Identity":
            raise CoinFTCalibrationError(f"{onnx_path}: unexpected operator {op}; a CoinFT calibration is a plain ReLU MLP")
    if not weights:
        raise CoinFTCalibrationError(f"{onnx_path}: no MLP layer found")
    if relus_after != [1] * (len(weights) - 1) + [0]:
        raise CoinFTCalibrationError(
            f"{onnx_path}: ReLUs after the layers {relus_after}, expected one after each hidden layer and none after "
            "the output: this is not the SPEC 2 ReLU MLP, and would not give the file's own outputs"
        )
    return weights, biases


def find_stats_json(onnx_path: Path) -> Path:
    """The statistics JSON of a public ONNX calibration: same stem, ``<prefix>_norm.json``, or the only one in the folder."""
    folder = onnx_path.parent
    prefix = onnx_path.stem.split("_")[0]
    for candidate in (folder / f"{onnx_path.stem}_norm.json", onnx_path.with_suffix(".json"), folder / f"{prefix}_norm.json"):
        if candidate.is_file():
            return candidate
    found = [p for p in sorted(folder.glob("*.json")) if "mu_x" in p.read_text(errors="ignore")]
    if len(found) == 1:
        return found[0]
    raise CoinFTCalibrationError(
        f"cannot tell which statistics JSON belongs to {onnx_path} (found {len(found)} in {folder}): "
        f"name it {prefix}_norm.json or pass stats_path"
    )


def load_calibration(path: str | Path, stats_path: str | Path | None = None) -> CoinFTCalibration:
    """Load a calibration: our JSON/safetensors pair, a public ONNX (+ statistics JSON), or a folder holding one."""
    path = Path(path)
    if path.is_dir():
        if (path / f"{OUR_STEM}.json").is_file():
            return _load_ours(path / f"{OUR_STEM}.json")
        onnx_files = sorted(path.glob("*.onnx"))
        if len(onnx_files) != 1:
            raise CoinFTCalibrationError(
                f"{path} holds {len(onnx_files)} ONNX files and no {OUR_STEM}.json: pass the calibration file itself"
            )
        path = onnx_files[0]
    if not path.exists():
        raise CoinFTCalibrationError(f"calibration file {path} does not exist: pass the .onnx (public) or {OUR_STEM}.json (ours)")
    suffix = path.suffix.lower()
    if suffix == ".safetensors":
        return _load_ours(path.with_suffix(".json"))
    if suffix == ".json":
        meta = _read_json(path)
        if meta.get("format") == OUR_FORMAT:
            return _load_ours(path)
        raise CoinFTCalibrationError(f"{path} holds statistics only: pass the ONNX model it belongs to (its .onnx file)")
    if suffix != ".onnx":
        raise CoinFTCalibrationError(f"{path}: unknown calibration file type '{suffix}' (expected .onnx, .json or .safetensors)")
    weights, biases = _mlp_from_onnx(path)
    stats_file = Path(stats_path) if stats_path is not None else find_stats_json(path)
    stats = NormalisationStats.from_dict(_read_json(stats_file), source=str(stats_file))
    return CoinFTCalibration(weights, biases, stats, source=str(path), metadata={"stats_path": str(stats_file)})
