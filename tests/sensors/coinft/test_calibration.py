"""Calibration: parity with onnxruntime on the real public files, our format, bad files."""

from __future__ import annotations

import itertools
import json

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch
from onnx import TensorProto, helper, numpy_helper

from lerobot_umift.sensors.coinft.calibration import (
    LAYER_SIZES,
    CoinFTCalibration,
    NormalisationStats,
    load_calibration,
)
from lerobot_umift.sensors.coinft.errors import CoinFTCalibrationError

from .conftest import PUBLIC_JSON, PUBLIC_ONNX


def _onnx_wrench(onnx_path, stats: NormalisationStats, counts: np.ndarray) -> np.ndarray:
    session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    x = ((counts - stats.mu_x) / stats.sd_x).astype(np.float32)
    y = session.run(None, {session.get_inputs()[0].name: x})[0].astype(np.float64)
    return y * stats.sd_y + stats.mu_y


def _counts(stats: NormalisationStats, n: int = 4000, seed: int = 0) -> np.ndarray:
    # Cover the training range and well beyond it (3 sd), where ReLU regions change.
    return np.random.default_rng(seed).normal(stats.mu_x, 3 * stats.sd_x, size=(n, 12))


def _random_calibration(seed: int = 0) -> CoinFTCalibration:
    rng = np.random.default_rng(seed)
    weights = [rng.normal(0, 1 / np.sqrt(a), size=(a, b)) for a, b in itertools.pairwise(LAYER_SIZES)]
    biases = [rng.normal(0, 0.1, size=b) for b in LAYER_SIZES[1:]]
    stats = NormalisationStats(rng.normal(0, 100, 12), rng.uniform(50, 500, 12), rng.normal(0, 1, 6), rng.uniform(0.05, 5, 6))
    return CoinFTCalibration(weights, biases, stats)


def test_real_public_pair_matches_onnxruntime(public_calibration_dir):
    calibration = load_calibration(public_calibration_dir / PUBLIC_ONNX)
    assert calibration.layer_sizes == LAYER_SIZES
    counts = _counts(calibration.stats)
    reference = _onnx_wrench(public_calibration_dir / PUBLIC_ONNX, calibration.stats, counts)
    # Both run the MLP in float32, in different summation orders: at 3 sd the forces reach 200 N, where
    # one float32 rounding is 2.4e-5 N (onnxruntime 1.32's kernels differ from ours by up to 3.6e-5 N).
    # So each channel is compared to a millionth of its largest value; a wrong weight or layer is off by newtons.
    scale = np.abs(reference).max(axis=0)
    np.testing.assert_allclose(calibration.calibrate(counts) / scale, reference / scale, atol=1e-6, rtol=0)
    # The torch module (training/export path) gives the same wrench.
    with torch.no_grad():
        x = torch.from_numpy(((counts - calibration.stats.mu_x) / calibration.stats.sd_x).astype(np.float32))
        y = calibration.to_module()(x).double().numpy() * calibration.stats.sd_y + calibration.stats.mu_y
    np.testing.assert_allclose(y / scale, reference / scale, atol=1e-6, rtol=0)
    # Outputs are not trivially constant: the test would catch a wrong layer order.
    assert np.ptp(reference, axis=0).min() > 1e-2


def test_real_pair_found_from_folder_and_batched_shapes(public_calibration_dir):
    calibration = load_calibration(public_calibration_dir)  # the folder: finds the ONNX and NFT4_norm.json
    stats = json.loads((public_calibration_dir / PUBLIC_JSON).read_text())
    np.testing.assert_allclose(calibration.stats.mu_y, stats["mu_y"])
    counts = _counts(calibration.stats, n=24).reshape(2, 3, 4, 12)
    out = calibration.calibrate(counts)
    assert out.shape == (2, 3, 4, 6)
    np.testing.assert_allclose(out.reshape(-1, 6), calibration.calibrate(counts.reshape(-1, 12)))
    # Zero tared counts (a sensor at rest) give the network's rest wrench, a finite value.
    assert np.all(np.isfinite(calibration.calibrate(np.zeros(12))))


def test_our_format_round_trips(tmp_path):
    calibration = _random_calibration()
    calibration.metadata = {"note": "unit test"}
    json_path = calibration.save(tmp_path / "cal")
    for path in (tmp_path / "cal", json_path, json_path.with_suffix(".safetensors")):
        loaded = load_calibration(path)
        counts = _counts(calibration.stats, n=100)
        np.testing.assert_array_equal(loaded.calibrate(counts), calibration.calibrate(counts))
        assert loaded.metadata == {"note": "unit test"}


def test_onnx_export_is_read_by_onnxruntime_and_by_us(tmp_path):
    calibration = _random_calibration(seed=3)
    calibration.save_onnx(tmp_path / "m.onnx", tmp_path / "m_norm.json")
    counts = _counts(calibration.stats, n=500)
    reference = _onnx_wrench(tmp_path / "m.onnx", calibration.stats, counts)
    np.testing.assert_allclose(calibration.calibrate(counts), reference, atol=1e-5, rtol=1e-6)
    np.testing.assert_allclose(load_calibration(tmp_path / "m.onnx").calibrate(counts), reference, atol=1e-5, rtol=1e-6)


def test_gemm_graph_as_torch_exports_it_is_read(tmp_path):
    calibration = _random_calibration(seed=5)
    nodes, inits, previous = [], [], "x"
    for i, (w, b) in enumerate(zip(calibration.weights, calibration.biases)):
        inits += [numpy_helper.from_array(np.ascontiguousarray(w.T), f"w{i}"), numpy_helper.from_array(b, f"b{i}")]
        nodes.append(helper.make_node("Gemm", [previous, f"w{i}", f"b{i}"], [f"g{i}"], transB=1))
        previous = f"g{i}"
        if i < len(calibration.weights) - 1:
            nodes.append(helper.make_node("Relu", [previous], [f"r{i}"]))
            previous = f"r{i}"
    graph = helper.make_graph(
        nodes,
        "g",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, [None, 12])],
        [helper.make_tensor_value_info(previous, TensorProto.FLOAT, [None, 6])],
        inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.save(model, str(tmp_path / "gemm.onnx"))
    (tmp_path / "stats.json").write_text(json.dumps(calibration.stats.to_dict()))
    loaded = load_calibration(tmp_path / "gemm.onnx", stats_path=tmp_path / "stats.json")
    counts = _counts(calibration.stats, n=200)
    np.testing.assert_allclose(
        loaded.calibrate(counts), _onnx_wrench(tmp_path / "gemm.onnx", calibration.stats, counts), atol=1e-5, rtol=1e-6
    )


def test_wrong_shapes_are_named(tmp_path, public_calibration_dir):
    stats = json.loads((public_calibration_dir / PUBLIC_JSON).read_text())
    stats["mu_x"] = stats["mu_x"][:11]
    (public_calibration_dir / PUBLIC_JSON).write_text(json.dumps(stats))  # the temporary copy
    with pytest.raises(CoinFTCalibrationError, match="'mu_x' must hold 12 values, got 11"):
        load_calibration(public_calibration_dir / PUBLIC_ONNX)

    calibration = _random_calibration()
    calibration.weights[0] = calibration.weights[0][:10]
    with pytest.raises(CoinFTCalibrationError, match="maps 10 inputs to 6 outputs"):
        CoinFTCalibration(calibration.weights, calibration.biases, calibration.stats, source="x.onnx")

    with pytest.raises(CoinFTCalibrationError, match="do not chain"):
        bad = _random_calibration()
        CoinFTCalibration(bad.weights[:2] + bad.weights[3:], bad.biases[:2] + bad.biases[3:], bad.stats)

    (tmp_path / "junk.onnx").write_bytes(b"not a model")
    with pytest.raises(CoinFTCalibrationError, match="not a readable ONNX model"):
        load_calibration(tmp_path / "junk.onnx", stats_path=public_calibration_dir / PUBLIC_JSON)
    with pytest.raises(CoinFTCalibrationError, match="holds statistics only"):
        load_calibration(public_calibration_dir / PUBLIC_JSON)
    with pytest.raises(CoinFTCalibrationError, match="does not exist"):
        load_calibration(tmp_path / "missing.onnx")
    with pytest.raises(CoinFTCalibrationError, match="must be positive"):
        NormalisationStats(np.zeros(12), np.zeros(12), np.zeros(6), np.ones(6))


def test_calibrate_rejects_wrong_channel_count():
    with pytest.raises(ValueError, match="12 channels"):
        _random_calibration().calibrate(np.zeros((3, 11)))


def _mlp_onnx(path, relu_after: list[bool]) -> None:
    """A MatMul+Add MLP of LAYER_SIZES with a Relu after the layers marked in ``relu_after``."""
    rng = np.random.default_rng(0)
    nodes, inits, prev = [], [], "input"
    for i, (a, b) in enumerate(itertools.pairwise(LAYER_SIZES)):
        inits += [
            numpy_helper.from_array(rng.normal(0, 1 / np.sqrt(a), (a, b)).astype(np.float32), f"w{i}"),
            numpy_helper.from_array(rng.normal(0, 0.1, b).astype(np.float32), f"b{i}"),
        ]
        nodes += [helper.make_node("MatMul", [prev, f"w{i}"], [f"m{i}"]), helper.make_node("Add", [f"m{i}", f"b{i}"], [f"a{i}"])]
        prev = f"a{i}"
        if relu_after[i]:
            nodes.append(helper.make_node("Relu", [prev], [f"r{i}"]))
            prev = f"r{i}"
    graph = helper.make_graph(
        nodes, "mlp", [helper.make_tensor_value_info("input", TensorProto.FLOAT, [None, 12])],
        [helper.make_tensor_value_info(prev, TensorProto.FLOAT, [None, 6])], inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.save(model, str(path))
    stats = {"mu_x": [0.0] * 12, "sd_x": [1.0] * 12, "mu_y": [0.0] * 6, "sd_y": [1.0] * 6}
    path.with_name(path.stem + "_norm.json").write_text(json.dumps(stats))


LAYERS = len(LAYER_SIZES) - 1
SPEC_RELUS = [True] * (LAYERS - 1) + [False]  # one after each hidden layer, none after the output


@pytest.mark.parametrize(
    "relu_after",
    [[False] * LAYERS, [True] * LAYERS, [True, False] + SPEC_RELUS[2:]],
    ids=["no relu", "relu after the output", "a hidden layer without relu"],
)
def test_an_onnx_mlp_with_other_activations_is_refused(tmp_path, relu_after):
    _mlp_onnx(tmp_path / "x.onnx", relu_after)
    with pytest.raises(CoinFTCalibrationError, match="expected one after each hidden layer"):
        load_calibration(tmp_path / "x.onnx")


def test_an_onnx_relu_mlp_loads_and_matches_onnxruntime(tmp_path):
    _mlp_onnx(tmp_path / "x.onnx", SPEC_RELUS)
    calibration = load_calibration(tmp_path / "x.onnx")
    counts = np.random.default_rng(1).normal(size=(50, 12))
    reference = _onnx_wrench(tmp_path / "x.onnx", calibration.stats, counts)
    np.testing.assert_allclose(calibration.calibrate(counts), reference, atol=1e-4)
