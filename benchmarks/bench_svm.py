"""Fit time of the SVM solvers of core.classifiers beside plain scikit-learn.

One realistic problem: n = 600 windows of 4 channels × 21 samples (84 features), about
1 transient in 20, with preprocessing as in SPEC §3 (per-window offset removal, channels
prescaled to similar magnitude). Each fit is timed ``--runs`` times (after one warm-up fit)
and the median is reported, with its ratio to the scikit-learn estimator of the same
model family timed in the same process: SVC(kernel="rbf") for the dual SVM and
LinearSVC for the primal SVM. Prints a Markdown table.

A second table shows how the primal SVM's fit time grows with n (``--sizes``, default 1k,
10k and 50k windows of the same kind, ``--strength`` scales the transients): the interior
point (``solver="interior_point"``), libsvm (``solver="fast"``, the kernel dual, super-linear
in n) and LinearSVC, median of
``--scale-runs`` fits (no warm-up) each, with the decision gap of the interior point to
libsvm. libsvm is skipped above ``--libsvm-max-n``.

    .venv/bin/python benchmarks/bench_svm.py [--runs 7] [--P 1.0] [--sizes 1000 10000 50000]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from sklearn.svm import SVC, LinearSVC

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _common import machine, median_seconds

from core.classifiers import DualSVM, PrimalSVM

N_WINDOWS, N_CHANNELS, WINDOW, POSITIVE_RATE = 600, 4, 21, 1 / 21


def make_windows(
    seed: int = 0, n: int = N_WINDOWS, strength: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Force/torque-like windows: drifting, noisy background; a snap transient in positives.

    The snap is a sharp step with a decaying ringing, anchored at the window centre, with a
    random amplitude per channel (times ``strength``: smaller is harder, the classes overlap
    more) and a jitter of ±1 sample; channels have different natural scales (as forces and
    torques do) before prescaling.
    """
    rng = np.random.default_rng(seed)
    y = np.where(rng.random(n) < POSITIVE_RATE, 1, -1)
    t = np.arange(WINDOW, dtype=np.float64)
    drift = rng.normal(0.0, 0.05, size=(n, N_CHANNELS, 1)) * t
    noise = rng.normal(0.0, 0.3, size=(n, N_CHANNELS, WINDOW)).cumsum(axis=2) * 0.4
    windows = drift + noise
    centre = WINDOW // 2 + rng.integers(-1, 2, size=n)
    lag = t[None, :] - centre[:, None]
    snap = np.where(lag >= 0, -1.0 + 0.6 * np.exp(-lag / 3.0) * np.cos(1.9 * lag), 0.0)
    amplitude = strength * rng.uniform(0.6, 1.6, size=(n, N_CHANNELS)) * np.array([1.0, 0.7,
                                                                                        0.4, 0.2])
    windows += np.where(y[:, None, None] > 0, amplitude[:, :, None] * snap[:, None, :], 0.0)
    windows *= np.array([20.0, 15.0, 2.0, 0.5])[None, :, None]  # N, N, Nm, Nm
    windows -= windows.mean(axis=2, keepdims=True)  # offset removal ("window")
    windows /= windows.std(axis=(0, 2), keepdims=True)  # prescaling (S III-B)
    return windows.reshape(n, N_CHANNELS * WINDOW), y


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--P", type=float, default=1.0)
    parser.add_argument("--sizes", type=int, nargs="*", default=[1000, 10000, 50000])
    parser.add_argument("--scale-runs", type=int, default=3)
    parser.add_argument("--libsvm-max-n", type=int, default=50000)
    parser.add_argument("--strength", type=float, default=1.0,
                        help="transient amplitude factor of the scaling table's windows")
    parser.add_argument("--scaling-only", action="store_true")
    args = parser.parse_args()
    if args.scaling_only:
        print(f"Command: `{' '.join([Path(sys.executable).name, *sys.argv])}`  ")
        print(f"Machine: {machine()}  ")
        print_scaling(args.sizes, args.P, max(1, args.scale_runs), args.libsvm_max_n,
                      args.strength)
        return
    runs, P = max(5, args.runs), args.P
    X, y = make_windows()
    length_scale = float(X.shape[1])  # ‖x − z‖² ≈ 2D for prescaled windows
    X_eval = make_windows(seed=1)[0]

    models = {
        "PrimalSVM(solver='fast')": lambda: PrimalSVM(P=P, solver="fast").fit(X, y),
        "PrimalSVM(solver='interior_point')": lambda: PrimalSVM(
            P=P, solver="interior_point").fit(X, y),
        "PrimalSVM(solver='cvxpy')": lambda: PrimalSVM(P=P, solver="cvxpy").fit(X, y),
        "sklearn LinearSVC(C=P)": lambda: LinearSVC(C=P).fit(X, y),
        "DualSVM(solver='fast')": lambda: DualSVM(P=P, length_scale=length_scale,
                                                  solver="fast").fit(X, y),
        "DualSVM(solver='cvxpy')": lambda: DualSVM(P=P, length_scale=length_scale,
                                                   solver="cvxpy").fit(X, y),
        "sklearn SVC(kernel='rbf', gamma=1/l, C=P)": lambda: SVC(
            C=P, kernel="rbf", gamma=1.0 / length_scale).fit(X, y),
    }
    reference = {"Primal": "sklearn LinearSVC(C=P)",
                 "Dual": "sklearn SVC(kernel='rbf', gamma=1/l, C=P)"}
    seconds = {name: median_seconds(fit, runs=runs) for name, fit in models.items()}

    gaps = {}
    for cls, extra in ((PrimalSVM, {}), (DualSVM, {"length_scale": length_scale})):
        fast = cls(P=P, solver="fast", **extra).fit(X, y)
        exact = cls(P=P, solver="cvxpy", **extra).fit(X, y)
        f, e = fast.decision_function(X_eval), exact.decision_function(X_eval)
        same_sv = np.array_equal(np.sort(fast.support_), np.sort(exact.support_))
        gaps[cls.__name__] = (float(np.max(np.abs(f - e) / np.maximum(1.0, np.abs(e)))),
                              same_sv, len(exact.support_))

    print(f"Command: `{' '.join([Path(sys.executable).name, *sys.argv])}`  ")
    print(f"Machine: {machine()}  ")
    print(f"Problem: n={X.shape[0]} windows × D={X.shape[1]} ({N_CHANNELS} channels × "
          f"{WINDOW} samples), {int(np.sum(y > 0))} positives; P={P}, l={length_scale:g}; "
          f"median of {runs} fits\n")
    print("| fit | median s | ratio vs sklearn |")
    print("|---|---:|---:|")
    for name, sec in seconds.items():
        ref = next((r for prefix, r in reference.items() if name.startswith(prefix)), name)
        print(f"| {name} | {sec:.4f} | {sec / seconds[ref]:.2f}× {ref.split('(')[0]} |")
    print("\n| model | max rel. decision gap fast vs cvxpy | same SVs | #SV |")
    print("|---|---:|---|---:|")
    for name, (gap, same, n_sv) in gaps.items():
        print(f"| {name} | {gap:.1e} | {same} | {n_sv} |")
    if args.sizes:
        print_scaling(args.sizes, P, max(1, args.scale_runs), args.libsvm_max_n, args.strength)


def print_scaling(
    sizes: list[int], P: float, runs: int, libsvm_max_n: int, strength: float
) -> None:
    """Primal SVM fit time against n: interior point, libsvm and LinearSVC (median of runs)."""
    print(f"\nPrimal SVM fit time against n (D={N_CHANNELS * WINDOW}, transient strength "
          f"{strength}, P={P}, median of {runs} "
          "fits, no warm-up; gap = max relative decision gap interior point vs libsvm):\n")
    print("| n | #SV | interior point s | libsvm SVC s | LinearSVC s | libsvm / IP | gap |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for n in sizes:
        print(scaling_row(n, P, runs, n <= libsvm_max_n, strength), flush=True)


def timed(fit: Callable[[], Any], runs: int) -> tuple[float, Any]:
    """(median wall time of ``runs`` calls of ``fit``, the last fitted model)."""
    seconds, model = [], None
    for _ in range(runs):
        start = time.perf_counter()
        model = fit()
        seconds.append(time.perf_counter() - start)
    return float(np.median(seconds)), model


def scaling_row(n: int, P: float, runs: int, with_libsvm: bool, strength: float) -> str:
    """One Markdown row of the scaling table for n windows."""
    X, y = make_windows(seed=2, n=n, strength=strength)
    t_fast, fast = timed(lambda: PrimalSVM(P=P, solver="interior_point").fit(X, y), runs)
    t_lin, _ = timed(lambda: LinearSVC(C=P).fit(X, y), runs)
    if not with_libsvm:
        return f"| {n} | {len(fast.support_)} | {t_fast:.3f} | not run | {t_lin:.3f} | – | – |"
    t_svm, exact = timed(lambda: PrimalSVM(P=P, solver="fast").fit(X, y), runs)
    f, e = fast.decision_function(X), exact.decision_function(X)
    gap = float(np.max(np.abs(f - e) / np.maximum(1.0, np.abs(e))))
    return (f"| {n} | {len(fast.support_)} | {t_fast:.3f} | {t_svm:.3f} | {t_lin:.3f} | "
            f"{t_svm / t_fast:.1f}× | {gap:.1e} |")


if __name__ == "__main__":
    main()
