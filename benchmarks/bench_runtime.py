"""The runtime detector for every kind: batch scan, streaming push latency, onnxruntime.

    .venv/bin/python benchmarks/bench_runtime.py [--pushes 20000] [--runs 7]

One 6-channel force/torque recording (Fx..Tz) of 10,000 samples (40 s at 250 Hz), a
drifting random walk with sensor noise, prescaled as training would (1/σ per channel).
Detectors with typical trained sizes and random parameters: LS on Fz+Tz (npre 10,
npost 3); primal SVM on Fz+Tx+Tz (20, 5); AdaBoost with 100 stumps on Fz+Tz (15, 3); dual
SVM with 400 support vectors on Fz+Tz (20, 5; l = D); the Elman RNN of the RNN procedure
on all 6 channels with 6 hidden units (H = C, K Sec. II-A) at K's final window (5, 3),
plus windows of 21 and 61 samples (npre = npost = 10 and the n_max of 30).

Per detector and offset mode: ``scan`` windows/s (median of ``--runs``); ``push``
latency p50/p99/max over ``--pushes`` pushes after warm-up (``core.runtime.push_times``,
one ``time.perf_counter_ns`` pair per push, the stream cycling through the recording);
the peer, in the same process: the ``push`` this issue replaced (one ``score_windows``
call on a freshly assembled window per sample, kept below as ``legacy_push``). ONNX: the
exported ``model.onnx`` (``core.onnx_export.detector_to_onnx``) in onnxruntime on the same
preprocessed windows: batch windows/s (default threads, median of ``--runs``) and one
``session.run`` per window (1 thread, as a controller loop would call it) p50/p99.

``--c``: instead, the push latency of the bundle's ``model.c`` (``core.c_export``, built
with ``cc -std=c99 -O2``; each ``transient_push`` timed with ``clock_gettime``) beside
numpy's ``Detector.push`` and onnxruntime's one-window ``session.run``, p50/p99 as the
median over ``--runs`` runs of ``--pushes`` pushes each.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _common import machine, median_seconds

from core.preprocessing import Preprocessing, baseline_mean, fit_preprocessing
from core.runtime import Detector, push_times
from core.windows import remove_window_mean

CHANNELS = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")
N_SAMPLES, RATE = 10_000, 250.0

#: kind, channel indices, npre, npost, size (stumps / support vectors), note
CONFIGS = [
    ("ls", (2, 5), 10, 3, None, "Fz+Tz"),
    ("primal_svm", (2, 3, 5), 20, 5, None, "Fz+Tx+Tz"),
    ("boost", (2, 5), 15, 3, 100, "Fz+Tz, 100 stumps"),
    ("dual_svm", (2, 5), 20, 5, 400, "Fz+Tz, 400 SVs"),
    ("rnn", tuple(range(6)), 5, 3, None, "6 ch, H 6"),
    ("rnn", tuple(range(6)), 10, 10, None, "6 ch, H 6"),
    ("rnn", tuple(range(6)), 30, 30, None, "6 ch, H 6"),
]


def make_recording(seed: int = 0) -> np.ndarray:
    """Forces in N and torques in N·m: offsets, slow drift, white sensor noise."""
    rng = np.random.default_rng(seed)
    offset = np.array([0.8, -1.5, 12.0, 0.05, -0.02, 0.01])
    noise = np.array([0.05, 0.05, 0.08, 0.002, 0.002, 0.001])
    drift = rng.normal(size=(N_SAMPLES, 6)).cumsum(axis=0) * noise * 0.1
    return offset + drift + rng.normal(size=(N_SAMPLES, 6)) * noise


def make_params(kind: str, d: int, h: int, size: int | None, rng) -> dict:
    if kind in ("ls", "primal_svm"):
        return {"coef": rng.normal(size=d) / np.sqrt(d), "intercept": np.array(-0.5)}
    if kind == "boost":
        return {"feature": rng.integers(0, d, size).astype(np.int64),
                "threshold": rng.normal(size=size), "polarity": rng.choice([-1.0, 1.0], size),
                "alpha": rng.uniform(0.05, 1.0, size)}
    if kind == "dual_svm":
        return {"support_vectors": rng.normal(size=(size, d)), "dual_coef": rng.normal(size=size),
                "intercept": np.array(0.1), "length_scale": np.array(float(d))}
    return {"U": rng.normal(size=(h, h)) / np.sqrt(h), "W": rng.normal(size=(h, h)) * 0.3,
            "b": rng.normal(size=h) * 0.1, "V": rng.normal(size=(2, h)), "c": rng.normal(size=2)}


def make_detector(config, offset: str, data: np.ndarray, rng) -> Detector:
    kind, select, npre, npost, size, _ = config
    d = len(select) * (npre + 1 + npost)
    prep = fit_preprocessing([data], offset, 25)
    return Detector(kind=kind, params=make_params(kind, d, len(select), size, rng),
                    dataset_channels=CHANNELS, channel_indices=select, npre=npre, npost=npost,
                    preprocessing=prep, sample_rate_hz=RATE)


class LegacyPush:
    """``Detector.push`` as it was before this issue: a 2L ring of raw samples, then per
    sample a window assembled with fresh arrays and one ``score_windows`` call."""

    def __init__(self, det: Detector) -> None:
        self.det, self.length = det, det.window_length
        self.select, self.scale = list(det.channel_indices), det.preprocessing.scale[
            list(det.channel_indices)]
        self.prep: Preprocessing = det.preprocessing
        self.ring = np.zeros((2 * self.length, len(self.select)))
        self.baseline_rows = np.zeros((self.prep.baseline_samples, len(self.select)))
        self.offset, self.count = None, 0

    def push(self, sample):
        values = np.asarray(sample, dtype=np.float64).reshape(-1)[self.select]
        length, n = self.length, self.count
        self.ring[n % length] = values
        self.ring[n % length + length] = values
        self.count = n + 1
        if self.prep.offset == "baseline" and self.offset is None:
            b = self.prep.baseline_samples
            self.baseline_rows[n] = values
            if n + 1 < b:
                return None
            self.offset = baseline_mean(self.baseline_rows, b)
        if n + 1 < length:
            return None
        start = (n + 1) % length
        raw = self.ring[start : start + length]
        if self.prep.offset == "baseline":
            window = ((raw - self.offset) * self.scale).T[None]
        else:
            window = remove_window_mean((raw * self.scale).T[None])
        return float(self.det.score_windows(window.reshape(1, -1))[0])


def legacy_times(det: Detector, data: np.ndarray, n: int) -> np.ndarray:
    legacy, rows = LegacyPush(det), list(data)
    warmup = max(det.window_length, det.preprocessing.baseline_samples) + 200
    for i in range(warmup):
        legacy.push(rows[i])
    times = np.zeros(n, dtype=np.int64)
    for i in range(n):
        row = rows[(warmup + i) % len(rows)]
        t0 = time.perf_counter_ns()
        legacy.push(row)
        times[i] = time.perf_counter_ns() - t0
    return times


def onnx_figures(det: Detector, X: np.ndarray, runs: int, n_single: int) -> dict:
    import onnxruntime as ort

    from core.onnx_export import detector_to_onnx

    model = detector_to_onnx(det)
    length, width = det.window_length, len(det.channels)
    windows = np.ascontiguousarray(
        X.reshape(-1, width, length).transpose(0, 2, 1), dtype=np.float32)
    batch = ort.InferenceSession(model, providers=["CPUExecutionProvider"])
    options = ort.SessionOptions()
    options.intra_op_num_threads = options.inter_op_num_threads = 1
    single = ort.InferenceSession(model, options, providers=["CPUExecutionProvider"])
    scores = batch.run(None, {"windows": windows})[0]
    reference = det.score_windows(X)
    gap = float(np.max(np.abs(scores - reference)) / max(1.0, float(np.max(np.abs(reference)))))
    t_batch = median_seconds(lambda: batch.run(None, {"windows": windows}), runs=runs)
    ones = [windows[i : i + 1] for i in range(min(n_single, windows.shape[0]))]
    for w in ones[:200]:
        single.run(None, {"windows": w})
    times = np.zeros(n_single, dtype=np.int64)
    for i in range(n_single):
        w = ones[i % len(ones)]
        t0 = time.perf_counter_ns()
        single.run(None, {"windows": w})
        times[i] = time.perf_counter_ns() - t0
    p50, p99 = np.percentile(times / 1000, [50, 99])
    return {"batch": windows.shape[0] / t_batch, "p50": p50, "p99": p99, "gap": gap}


C_BENCH = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "model.h"

/* bench T WARMUP N < T samples (doubles): N timed pushes cycling through the samples;
 * prints one push time in ns per line. */
int main(int argc, char **argv)
{
    static transient_detector d;
    long t = atol(argv[1]), warmup = atol(argv[2]), n = atol(argv[3]), i;
    double *samples = malloc(sizeof(double) * TRANSIENT_CHANNELS * t);
    long *ns = malloc(sizeof(long) * n);
    struct timespec a, b;
    volatile int sink = 0;
    if (argc < 4 || !samples || !ns ||
        fread(samples, sizeof(double) * TRANSIENT_CHANNELS, t, stdin) != (size_t)t)
        return 2;
    transient_init(&d);
    for (i = 0; i < warmup; ++i)
        sink += transient_push(&d, samples + (i % t) * TRANSIENT_CHANNELS);
    for (i = 0; i < n; ++i) {
        const double *s = samples + ((warmup + i) % t) * TRANSIENT_CHANNELS;
        clock_gettime(CLOCK_MONOTONIC, &a);
        sink += transient_push(&d, s);
        clock_gettime(CLOCK_MONOTONIC, &b);
        ns[i] = (b.tv_sec - a.tv_sec) * 1000000000L + (b.tv_nsec - a.tv_nsec);
    }
    for (i = 0; i < n; ++i)
        printf("%ld\n", ns[i]);
    return sink < 0;
}
"""


def c_push_times(det: Detector, data: np.ndarray, n: int, folder: Path) -> np.ndarray:
    """Nanoseconds of ``n`` ``transient_push`` calls of the detector's generated C."""
    from core.c_export import c_header, c_source

    program = folder / f"bench_{det.kind}_{det.preprocessing.offset}_{det.window_length}"
    (folder / "model.c").write_text(c_source(det))
    (folder / "model.h").write_text(c_header(det))
    (folder / "bench.c").write_text(C_BENCH)
    subprocess.run([shutil.which("cc") or "cc", "-std=c99", "-O2", "-o", str(program),
                    "bench.c", "model.c", "-lm"], cwd=folder, check=True)
    own = np.ascontiguousarray(data[:, list(det.channel_indices)], dtype=np.float64)
    warmup = max(det.window_length, det.preprocessing.baseline_samples) + 200
    done = subprocess.run([str(program), str(len(own)), str(warmup), str(n)],
                          input=own.tobytes(), capture_output=True, check=True)
    return np.array(done.stdout.split(), dtype=np.int64)


def median_percentiles(runs: list[np.ndarray]) -> tuple[float, float]:
    """p50 and p99 in µs, each the median over the runs."""
    p = np.array([np.percentile(t / 1000, [50, 99]) for t in runs])
    return float(np.median(p[:, 0])), float(np.median(p[:, 1]))


def c_table(args: argparse.Namespace, data: np.ndarray, rng) -> None:
    print(f"command: .venv/bin/python benchmarks/bench_runtime.py --c --pushes {args.pushes} "
          f"--runs {args.runs}\nmachine: {machine()}\n")
    print("| detector | offset | D | C push p50 / p99 µs | numpy push p50 / p99 µs | "
          "ONNX 1-window p50 / p99 µs | numpy ÷ C (p50) |")
    print("|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as scratch:
        for config in CONFIGS:
            name, _, npre, npost, _, note = config
            for offset in ("baseline", "window"):
                det = make_detector(config, offset, data, rng)
                X, _ = det.windows(data)
                c50, c99 = median_percentiles([c_push_times(det, data, args.pushes,
                                                            Path(scratch))
                                               for _ in range(args.runs)])
                n50, n99 = median_percentiles([push_times(det, data, args.pushes)
                                               for _ in range(args.runs)])
                onnx = [onnx_figures(det, X, 1, args.pushes) for _ in range(args.runs)]
                o50 = statistics.median(o["p50"] for o in onnx)
                o99 = statistics.median(o["p99"] for o in onnx)
                label = f"`{name}` {note}, npre {npre}, npost {npost}"
                print(f"| {label} | {offset} | {X.shape[1]} | {c50:.2f} / {c99:.2f} | "
                      f"{n50:.1f} / {n99:.1f} | {o50:.1f} / {o99:.1f} | {n50 / c50:.0f}× |")
                sys.stdout.flush()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pushes", type=int, default=20_000)
    parser.add_argument("--legacy-pushes", type=int, default=5_000)
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--skip-onnx", action="store_true")
    parser.add_argument("--c", action="store_true", help="C push latency beside numpy's")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    data = make_recording()
    if args.c:
        c_table(args, data, rng)
        return
    print(f"command: .venv/bin/python benchmarks/bench_runtime.py --pushes {args.pushes} "
          f"--runs {args.runs}\nmachine: {machine()}\n")
    print(f"one recording, {N_SAMPLES:,} samples × 6 channels; scan/ONNX batch: median of "
          f"{args.runs} runs; push: {args.pushes:,} pushes (old push: {args.legacy_pushes:,})\n")
    print("| detector | offset | D | scan windows/s | ONNX batch windows/s | scan ÷ ONNX | "
          "push p50 / p99 / max µs | old push p50 / p99 µs | ONNX 1-window p50 / p99 µs | "
          "push p99 ≤ 50 µs |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    gaps = []
    for config in CONFIGS:
        name, _, npre, npost, _, note = config
        for offset in ("baseline", "window"):
            det = make_detector(config, offset, data, rng)
            X, _ = det.windows(data)
            t_scan = median_seconds(lambda det=det: det.scan(data), runs=args.runs)
            scan_rate = X.shape[0] / t_scan
            times = push_times(det, data, args.pushes) / 1000
            p50, p99 = np.percentile(times, [50, 99])
            old = np.percentile(legacy_times(det, data, args.legacy_pushes) / 1000, [50, 99])
            if args.skip_onnx:
                onnx = {"batch": float("nan"), "p50": float("nan"), "p99": float("nan")}
            else:
                onnx = onnx_figures(det, X, args.runs, args.pushes)
                gaps.append((f"{name} {offset} L={det.window_length}", onnx["gap"]))
            label = f"`{name}` {note}, npre {npre}, npost {npost}"
            print(f"| {label} | {offset} | {X.shape[1]} | {scan_rate:,.0f} | "
                  f"{onnx['batch']:,.0f} | {scan_rate / onnx['batch']:.1f}× | "
                  f"{p50:.1f} / {p99:.1f} / {times.max():.0f} | {old[0]:.1f} / {old[1]:.1f} | "
                  f"{onnx['p50']:.1f} / {onnx['p99']:.1f} | {'yes' if p99 <= 50 else 'no'} |")
            sys.stdout.flush()
    if gaps:
        worst = max(gaps, key=lambda g: g[1])
        print(f"\nONNX (float32) vs numpy scores: largest gap {worst[1]:.1e} of max |score| "
              f"({worst[0]}); median over detectors {statistics.median(g for _, g in gaps):.1e}")


if __name__ == "__main__":
    main()
