"""The `onnx` back-end: the learned Match agent, an ONNX file from models/manifest.yaml run by
onnxruntime (TensorRT or CUDA execution providers when the box has them, else the CPU).

Match only, on the design-aligned inputs (the paper's M and M+F): each member's colour and
depth crop features (features.py) -> installed / not installed. Filter is the geometric
agent's (it is rules, not a model); the Base input (raw RGB alone) is not served.
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from typing import Any, ClassVar

import numpy as np

from appliance.agents.base import AgentBackend, AgentInputs, BackendUnavailableError
from appliance.agents.geometric import GeometricBackend
from appliance.agents.learned.features import N_FEATURES, member_features, overlaps
from appliance.agents.models import ModelFileError, ModelManifest, resolve_model
from appliance.agents.schemas import FilterReply

PREFERRED = ("TensorrtExecutionProvider", "CUDAExecutionProvider", "CPUExecutionProvider")


def providers() -> list[str]:
    """onnxruntime's execution providers here, best first."""
    import onnxruntime as ort

    have = ort.get_available_providers()
    return [p for p in PREFERRED if p in have] or list(have)


class OnnxBackend(AgentBackend):
    """Match decisions from the learned per-member model; Filter from the geometric agent."""

    name: ClassVar[str] = "onnx"

    def __init__(self, settings: Any, *, manifest: ModelManifest | None = None) -> None:
        self.settings = settings
        self._manifest = manifest
        self._session: Any = None
        self._lock = threading.Lock()
        self._filter = GeometricBackend()
        self.stats: Counter[str] = Counter()

    def available(self) -> tuple[bool, str]:
        """False without onnxruntime, or when the model file is missing or fails its sha256."""
        try:
            import onnxruntime  # noqa: F401
        except ImportError as exc:
            return False, f"onnxruntime is not installed ({exc}); pip install 'framewright[onnx]'"
        try:
            resolve_model(self.settings.model, self._manifest, suffixes=(".onnx",))
        except ModelFileError as exc:
            return False, str(exc)
        return True, ""

    def _load(self) -> Any:
        if self._session is None:
            import onnxruntime as ort

            path = resolve_model(self.settings.model, self._manifest, suffixes=(".onnx",)).path
            opts = ort.SessionOptions()
            opts.intra_op_num_threads = self.settings.n_threads
            try:
                self._session = ort.InferenceSession(str(path), opts, providers=providers())
            except Exception as exc:  # onnxruntime raises its own types for a bad file
                raise ModelFileError(f"onnxruntime cannot load {path}: {exc}") from None
            shape = self._session.get_inputs()[0].shape
            if shape[-1] != N_FEATURES:
                self._session = None
                raise ModelFileError(f"{path}: takes {shape[-1]} features, this box computes "
                                     f"{N_FEATURES}")
        return self._session

    def installed_probability(self, inputs: AgentInputs,
                              share: np.ndarray | None = None) -> np.ndarray:
        """P(installed) per design member, in design order."""
        if inputs.frame is None:
            raise BackendUnavailableError("the learned Match agent needs the RGB-D frame")
        x = member_features(inputs.frame, inputs.design, inputs.perception, share)
        with self._lock:
            session = self._load()
            started = time.perf_counter()
            (probs,) = session.run(None, {session.get_inputs()[0].name: x})
        self.stats["calls"] += 1
        self.stats["infer_us_total"] += round((time.perf_counter() - started) * 1e6)
        return np.asarray(probs)[:, 1]

    def match(self, inputs: AgentInputs) -> dict[str, Any]:
        """One decision per member: installed when P(installed) >= the threshold."""
        if inputs.mode == "base":
            raise BackendUnavailableError("Base (raw RGB alone) is not served; the learned "
                                          "Match agent reads the design-aligned inputs")
        share = overlaps(inputs.design, inputs.perception)
        p = self.installed_probability(inputs, share)
        rect_ids = [r.id for r in inputs.perception.rectangles]
        out = []
        for i, c in enumerate(inputs.design.components):
            prob = float(p[i])
            j = int(share[i].argmax()) if rect_ids else -1
            rect = rect_ids[j] if j >= 0 and share[i, j] >= 1 / 3 else None
            yes = bool(prob >= self.settings.threshold)
            status = ("matched_with_high_confidence" if yes and rect and prob >= 0.9
                      else "partial_match" if yes else "not_matched")
            out.append({"component_id": c.component_id, "match_status": status,
                        "matched_to": rect if yes else None, "design_rectangle_id": None,
                        "inference_type": None,
                        "reason": f"learned model: P(installed) {prob:.2f}"})
        return {"filtered_rectangles": [r.id for r in inputs.perception.rectangles],
                "component_matches": out}

    def filter(self, inputs: AgentInputs) -> FilterReply:
        """The geometric agent's Filter (the learned model decides matches only)."""
        return self._filter.filter(inputs)

