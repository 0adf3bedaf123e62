"""Fit the auto-profile classifier (logistic regression) on rendered frames; score held out.

    .venv/bin/python -m tests.bench.fit_profile [--train 120] [--test 120] [--cache DIR]

Frames come from the real renderer (random_scene + render_frame, the reference design):
settings alternate, clutter, people and exposure (0.6..1.6, so brightness cannot help) vary
with the seed. Training seeds start at 10000, held-out seeds at 50000. Only cue vectors
are cached (``--cache``, default a folder in the temp dir). The fitted constants are printed
in the form of appliance/perception/settings.py's ``_AUTO_*`` block, with the training and
held-out accuracy, the unsure share, and the accuracy without the camera-model cue (band).
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

TRAIN_SEED, TEST_SEED = 10000, 50000


def scene_for(seed: int):  # noqa: ANN201
    """The scene and installed set of one seed (setting alternates with the seed)."""
    from appliance.sim.scene import LightSpec, random_scene

    rng = np.random.default_rng([seed, 17])
    setting = "outdoor" if seed % 2 else "indoor"
    clutter = bool(rng.random() < 0.5)
    people = int(rng.choice([0, 0, 1, 2])) if clutter or rng.random() < 0.3 else 0
    scene = random_scene(seed, setting, clutter, people)
    scene.light = LightSpec(exposure=float(rng.uniform(0.6, 1.6)))
    return scene, rng


def cue_rows(design, seeds: list[int], cache: Path) -> list[dict]:  # noqa: ANN001
    """Cue vectors (and the true setting) of the frames of ``seeds``, cached per seed."""
    from appliance.perception.profile import profile_cues
    from appliance.sim.buildorder import draw_state
    from appliance.sim.render import render_frame

    cache.mkdir(parents=True, exist_ok=True)
    rows = []
    for seed in seeds:
        path = cache / f"{seed}.json"
        if path.exists():
            rows.append(json.loads(path.read_text()))
            continue
        scene, rng = scene_for(seed)
        installed, _ = draw_state(design, rng)
        frame = render_frame(design, installed, scene)
        row = {"seed": seed, "setting": scene.setting, "clutter": scene.clutter,
               "people": scene.people, "cues": profile_cues(frame)}
        path.write_text(json.dumps(row))
        rows.append(row)
    return rows


def fit_logistic(X: np.ndarray, y: np.ndarray, ridge: float = 1.0, iterations: int = 50
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Standardise X, then ridge-penalised logistic regression by Newton steps."""
    mean = np.nanmean(X, axis=0)
    X = np.where(np.isfinite(X), X, mean)  # an unmeasurable cue counts as the average
    scale = X.std(axis=0)
    scale = np.where(scale > 1e-12, scale, 1.0)
    Z = np.c_[(X - mean) / scale, np.ones(len(X))]
    w = np.zeros(Z.shape[1])
    pen = np.full(Z.shape[1], ridge)
    pen[-1] = 0.0
    for _ in range(iterations):
        p = 1.0 / (1.0 + np.exp(-np.clip(Z @ w, -40, 40)))
        grad = Z.T @ (p - y) + pen * w
        H = (Z * (p * (1 - p))[:, None]).T @ Z + np.diag(pen) + 1e-9 * np.eye(len(w))
        step = np.linalg.solve(H, grad)
        w -= step
        if np.abs(step).max() < 1e-8:
            break
    return mean, scale, w[:-1], float(w[-1])


def score(rows: list[dict], cues: list[str], mean, scale, weights, bias, margin: float  # noqa: ANN001
          ) -> tuple[float, float, float]:
    """(accuracy of the decision with the unsure fallback, accuracy of sign alone, unsure share)."""
    from appliance.perception.profile import classify
    from appliance.perception.settings import AutoProfileSettings

    s = AutoProfileSettings(cues=cues, mean=list(mean), scale=list(scale), weights=list(weights),
                            bias=bias, margin=margin)
    dec = [classify(r["cues"], s) for r in rows]
    right = np.mean([d.profile == r["setting"] for d, r in zip(dec, rows, strict=True)])
    sign = np.mean([(d.p_outdoor > 0.5) == (r["setting"] == "outdoor")
                    for d, r in zip(dec, rows, strict=True)])
    unsure = np.mean([not d.sure for d in dec])
    return float(right), float(sign), float(unsure)


def main() -> None:
    """Fit on the training seeds, print the constants and the held-out figures."""
    from appliance.design.importer import import_design
    from appliance.perception.profile import CUES

    ap = argparse.ArgumentParser()
    ap.add_argument("--train", type=int, default=120)
    ap.add_argument("--test", type=int, default=120)
    ap.add_argument("--margin", type=float, default=0.3)
    ap.add_argument("--cache", default=str(Path(tempfile.gettempdir()) / "framewright-profile-cues"))
    args = ap.parse_args()
    design = import_design("configs/designs/reference-frame.dxf")
    cache = Path(args.cache)
    train = cue_rows(design, list(range(TRAIN_SEED, TRAIN_SEED + args.train)), cache)
    test = cue_rows(design, list(range(TEST_SEED, TEST_SEED + args.test)), cache)
    for cues, label in ((list(CUES), "all cues"), ([c for c in CUES if c != "band"], "without band")):
        X = np.array([[r["cues"][c] for c in cues] for r in train])
        y = np.array([r["setting"] == "outdoor" for r in train], float)
        mean, scale, weights, bias = fit_logistic(X, y)
        tr = score(train, cues, mean, scale, weights, bias, args.margin)
        te = score(test, cues, mean, scale, weights, bias, args.margin)
        print(f"# {label}: train {100 * tr[0]:.1f} % (sign {100 * tr[1]:.1f} %, unsure "
              f"{100 * tr[2]:.1f} %), held-out {100 * te[0]:.1f} % (sign {100 * te[1]:.1f} %, "
              f"unsure {100 * te[2]:.1f} %), {len(train)} / {len(test)} frames")
        print(f"_AUTO_CUES = {tuple(cues)!r}")
        print(f"_AUTO_MEAN = {tuple(round(float(v), 6) for v in mean)!r}")
        print(f"_AUTO_SCALE = {tuple(round(float(v), 6) for v in scale)!r}")
        print(f"_AUTO_WEIGHTS = {tuple(round(float(v), 4) for v in weights)!r}")
        print(f"_AUTO_BIAS = {round(bias, 4)!r}")
    for c in CUES:
        i = [r["cues"][c] for r in train + test if r["setting"] == "indoor"]
        o = [r["cues"][c] for r in train + test if r["setting"] == "outdoor"]
        print(f"# {c:13s} indoor {min(i):.4f}..{np.median(i):.4f}..{max(i):.4f}  "
              f"outdoor {min(o):.4f}..{np.median(o):.4f}..{max(o):.4f}")


if __name__ == "__main__":
    main()
