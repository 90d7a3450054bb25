"""Window extraction and batch scoring throughput (windows/s) against per-window loops.

    .venv/bin/python benchmarks/bench_windows.py

A 6-channel recording of 200,000 samples (800 s at 250 Hz); detectors on 4 channels with
npre = 15, npost = 5 (D = 84). Extraction is :meth:`Preprocessing.windows` (a strided view
and one copy); the peer is a Python loop slicing one window at a time. Scoring is
:meth:`Detector.score_windows` on the extracted windows (one batched product); the peer
scores the same windows one call per window, as :meth:`Detector.push` does.
"""

from __future__ import annotations

import sys

import numpy as np
from _common import machine, median_seconds

from core.preprocessing import Preprocessing
from core.runtime import Detector

N, C, CHANNELS, NPRE, NPOST = 200_000, 6, (0, 2, 3, 5), 15, 5
L = NPRE + 1 + NPOST
D = len(CHANNELS) * L


def params(kind: str, rng: np.random.Generator) -> dict:
    if kind in ("ls", "primal_svm"):
        return {"coef": rng.normal(size=D), "intercept": np.array(0.0)}
    if kind == "boost":
        return {"feature": rng.integers(0, D, 50), "threshold": rng.normal(size=50),
                "polarity": rng.choice([-1.0, 1.0], 50), "alpha": rng.uniform(size=50)}
    if kind == "dual_svm":
        return {"support_vectors": rng.normal(size=(50, D)), "dual_coef": rng.normal(size=50),
                "intercept": np.array(0.0), "length_scale": np.array(float(D))}
    h = len(CHANNELS)
    return {"U": rng.normal(size=(h, h)), "W": rng.normal(size=(h, h)) * 0.3,
            "b": rng.normal(size=h), "V": rng.normal(size=(2, h)), "c": rng.normal(size=2)}


def main() -> None:
    rng = np.random.default_rng(0)
    data = rng.normal(size=(N, C))
    prep = Preprocessing("baseline", 25, np.ones(C))
    prepared = prep.prepare(data)
    n_windows = prep.windows(prepared, CHANNELS, NPRE, NPOST)[0].shape[0]

    def naive_extract():
        start = max(NPRE, 24 - NPOST)
        return np.array([prepared[a - NPRE : a + NPOST + 1, list(CHANNELS)].T.ravel()
                         for a in range(start, N - NPOST)])

    t_fast = median_seconds(lambda: prep.windows(prepared, CHANNELS, NPRE, NPOST))
    t_naive = median_seconds(naive_extract, runs=3)
    print(f"command: .venv/bin/python benchmarks/bench_windows.py\nmachine: {machine()}\n")
    print(f"{n_windows:,} windows of D = {D} (4 channels × {L} samples), median of 5 runs\n")
    print("| step | batch windows/s | per-window loop windows/s | ratio |")
    print("|---|---|---|---|")
    print(f"| extraction (baseline offset) | {n_windows / t_fast:,.0f} | "
          f"{n_windows / t_naive:,.0f} | {t_naive / t_fast:.0f}× |")
    X, _ = prep.windows(prepared, CHANNELS, NPRE, NPOST)
    loop_n = 5_000
    for kind in ("ls", "primal_svm", "boost", "dual_svm", "rnn"):
        det = Detector(kind=kind, params=params(kind, rng), dataset_channels=[str(i) for i in
                       range(C)], channel_indices=CHANNELS, npre=NPRE, npost=NPOST,
                       preprocessing=prep, sample_rate_hz=250.0)
        t_batch = median_seconds(lambda det=det: det.score_windows(X))

        def loop(det=det):
            for row in X[:loop_n]:
                det.score_windows(row[None])

        t_loop = median_seconds(loop, runs=3) * (X.shape[0] / loop_n)
        print(f"| scoring `{kind}` | {X.shape[0] / t_batch:,.0f} | "
              f"{X.shape[0] / t_loop:,.0f} | {t_loop / t_batch:.0f}× |")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
