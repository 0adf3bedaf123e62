"""Training of the learned Match agent (dev only: numpy to fit, the `onnx` package to export).

Labelled simulator frames -> per-member features (features.py) with truth.json's installed
status (a misplaced board counts as not installed, as `eval pss` scores it) -> a small MLP
(standardise, dense + ReLU, dense, softmax) fitted full-batch with Adam from a fixed seed ->
an ONNX graph with the standardisation inside it. The box needs only onnxruntime.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from appliance.agents.learned.features import N_FEATURES, NAMES, member_features
from appliance.config import AppConfig
from appliance.design.model import Design


@dataclass
class Mlp:
    """The fitted network and the standardisation of its inputs."""

    mean: np.ndarray
    std: np.ndarray
    w1: np.ndarray
    b1: np.ndarray
    w2: np.ndarray
    b2: np.ndarray

    def probabilities(self, x: np.ndarray) -> np.ndarray:
        """(rows, 2) softmax, as the exported graph computes it."""
        h = np.maximum(((x - self.mean) / self.std) @ self.w1 + self.b1, 0.0)
        z = h @ self.w2 + self.b2
        z = np.exp(z - z.max(axis=1, keepdims=True))
        return z / z.sum(axis=1, keepdims=True)  # type: ignore[no-any-return]


def collect(design: Design, dataset: Path, config: AppConfig, max_frames: int | None = None,
            progress: Callable[[int, int], None] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Features and labels (1 = installed on its marks) of every scored member of every frame,
    each frame perceived with its true pose (training data, not a site's figure)."""
    from appliance.camera.frame import read_frame_dir
    from appliance.perception.pipeline import perceive
    from appliance.state.evaluate import dataset_frames, truth_installed

    xs, ys = [], []
    frames = dataset_frames(dataset)[:max_frames]
    ids = design.ids()
    for n, path in enumerate(frames, 1):
        frame = read_frame_dir(path)
        truth = frame.truth or {}
        if truth.get("T_camera_design") is not None:
            frame.camera = frame.camera.model_copy(update={"T_camera_design":
                                                           truth["T_camera_design"]})
        x = member_features(frame, design, perceive(frame, design, config.perception))
        installed, unscored = truth_installed(truth), set(truth.get("unscored", []))
        keep = [i for i, c in enumerate(ids) if c not in unscored]
        xs.append(x[keep])
        ys.append(np.array([ids[i] in installed for i in keep], np.int64))
        if progress is not None:
            progress(n, len(frames))
    return np.concatenate(xs), np.concatenate(ys)


def fit(x: np.ndarray, y: np.ndarray, seed: int = 27, hidden: int = 16, epochs: int = 600,
        lr: float = 0.02, l2: float = 1e-4) -> Mlp:
    """Full-batch Adam on class-balanced cross-entropy; same data and seed, same weights."""
    rng = np.random.default_rng(seed)
    mean = x.mean(axis=0).astype(np.float32)
    std = np.maximum(x.std(axis=0), 1e-3).astype(np.float32)
    xs = (x - mean) / std
    onehot = np.eye(2)[y]
    weight = np.where(y == 1, 0.5 / max(y.mean(), 1e-6), 0.5 / max(1 - y.mean(), 1e-6))
    params = [rng.normal(0, np.sqrt(2 / N_FEATURES), (N_FEATURES, hidden)), np.zeros(hidden),
              rng.normal(0, np.sqrt(1 / hidden), (hidden, 2)), np.zeros(2)]
    m = [np.zeros_like(p) for p in params]
    v = [np.zeros_like(p) for p in params]
    for step in range(1, epochs + 1):
        w1, b1, w2, b2 = params
        pre = xs @ w1 + b1
        h = np.maximum(pre, 0.0)
        z = h @ w2 + b2
        z = np.exp(z - z.max(axis=1, keepdims=True))
        p = z / z.sum(axis=1, keepdims=True)
        dz = (p - onehot) * weight[:, None] / len(y)
        dh = (dz @ w2.T) * (pre > 0)
        grads = [xs.T @ dh + l2 * w1, dh.sum(axis=0), h.T @ dz + l2 * w2, dz.sum(axis=0)]
        for i, g in enumerate(grads):
            m[i] = 0.9 * m[i] + 0.1 * g
            v[i] = 0.999 * v[i] + 0.001 * g * g
            params[i] = params[i] - lr * (m[i] / (1 - 0.9 ** step)) / (
                np.sqrt(v[i] / (1 - 0.999 ** step)) + 1e-8)
    f1, c1, f2, c2 = (p.astype(np.float32) for p in params)
    return Mlp(mean, std, f1, c1, f2, c2)


def export(mlp: Mlp, path: Path, note: str = "") -> Path:
    """Write the network as an ONNX graph: features (N, F) -> probabilities (N, 2)."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    inits = [numpy_helper.from_array(a, n) for a, n in (
        (mlp.mean, "mean"), (mlp.std, "std"), (mlp.w1, "w1"), (mlp.b1, "b1"), (mlp.w2, "w2"),
        (mlp.b2, "b2"))]
    nodes = [helper.make_node("Sub", ["features", "mean"], ["centred"]),
             helper.make_node("Div", ["centred", "std"], ["scaled"]),
             helper.make_node("Gemm", ["scaled", "w1", "b1"], ["hidden_pre"]),
             helper.make_node("Relu", ["hidden_pre"], ["hidden"]),
             helper.make_node("Gemm", ["hidden", "w2", "b2"], ["logits"]),
             helper.make_node("Softmax", ["logits"], ["probabilities"], axis=1)]
    graph = helper.make_graph(
        nodes, "framewright_match_mlp",
        [helper.make_tensor_value_info("features", TensorProto.FLOAT, ["members", N_FEATURES])],
        [helper.make_tensor_value_info("probabilities", TensorProto.FLOAT, ["members", 2])],
        inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)],
                              producer_name="framewright train-match")
    model.ir_version = 8  # readable by onnxruntime 1.17 and later
    helper.set_model_props(model, {"features": ",".join(NAMES), "note": note})
    onnx.checker.check_model(model)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(model.SerializeToString())
    return path
