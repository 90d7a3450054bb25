"""The real-time detector (SPEC §4): numpy only — no torch, no server.

:class:`Detector` scores a whole recording at once (:meth:`Detector.scan`, one batched
decision function) or one sample at a time (:meth:`Detector.push`, for a controller loop).
A score at sample ``s`` belongs to the window anchored at ``s − npost`` (SPEC §3). Stream
replay in :mod:`core.evaluation` runs this same class, so what is evaluated is what ships.

Streaming keeps the last window of preprocessed samples in a preallocated ring (every
sample written twice, so the window is always one contiguous slice) and scores it with a
small per-kind scorer whose parameters were permuted once to the ring's time-major layout;
a push allocates almost nothing and makes a fixed handful of numpy calls. The Elman RNN
with the ``baseline`` offset carries the hidden state of every window in flight (one
batched recurrence step per sample instead of a whole window's recurrence). Scores equal
:meth:`Detector.scan`'s up to floating-point rounding (the sums run in another order).
:func:`measure_latency` times :meth:`Detector.push` for the bundle's manifest.
"""

from __future__ import annotations

import functools
import os
import platform
import time
from collections.abc import Mapping, Sequence

import numpy as np

from .preprocessing import Preprocessing, baseline_mean
from .scoring import decision_scores
from .windows import window_length


class Detector:
    """A trained detector: classifier parameters plus the preprocessing and window geometry.

    ``channel_indices`` select the detector's channels among the recording's columns
    (``dataset_channels``); ``preprocessing.scale`` holds one factor per dataset channel.
    """

    def __init__(
        self,
        *,
        kind: str,
        params: Mapping[str, np.ndarray],
        dataset_channels: Sequence[str],
        channel_indices: Sequence[int],
        npre: int,
        npost: int,
        preprocessing: Preprocessing,
        sample_rate_hz: float,
        threshold: float = 0.0,
    ) -> None:
        self.kind = kind
        self.params = {k: np.asarray(v) for k, v in params.items()}
        self.dataset_channels = tuple(dataset_channels)
        self.channel_indices = tuple(int(i) for i in channel_indices)
        self.npre = int(npre)
        self.npost = int(npost)
        self.preprocessing = preprocessing
        self.sample_rate_hz = float(sample_rate_hz)
        self.threshold = float(threshold)
        self._select = list(self.channel_indices)
        self._scale = preprocessing.scale[self._select]
        # streaming buffers, allocated once: the ring of the last window, twice over
        length, width = self.window_length, len(self._select)
        self._length = length
        self._index = np.asarray(self._select, dtype=np.intp)
        self._sample_shape = (len(self.dataset_channels),)
        self._x = np.zeros(width)
        self._ring = np.zeros((2 * length, width))
        self._rows = list(self._ring)  # row views: no view is created per push
        self._by_baseline = preprocessing.offset == "baseline"
        self._baseline_rows = np.zeros((preprocessing.baseline_samples, width))
        self._stream: _Stream | None = None  # built on the first push
        self.reset()

    def __getstate__(self) -> dict:
        """Constructor arguments and the stream so far (the buffers' views are rebuilt)."""
        args = {name: getattr(self, name) for name in _ARGUMENTS}
        stream = {"ring": self._ring.copy(), "baseline_rows": self._baseline_rows.copy(),
                  "offset": self._offset, "count": self._count}
        return {"arguments": args, "stream": stream}

    def __setstate__(self, state: dict) -> None:
        self.__init__(**state["arguments"])
        stream = state["stream"]
        self._ring[...] = stream["ring"]
        self._baseline_rows[...] = stream["baseline_rows"]
        self._offset, self._count = stream["offset"], stream["count"]
        if self._offset is not None and self._count:  # the RNN's windows in flight
            self._stream = _build_stream(self)
            self._stream.start(self._count - 1)

    @property
    def channels(self) -> tuple[str, ...]:
        return tuple(self.dataset_channels[i] for i in self.channel_indices)

    @property
    def window_length(self) -> int:
        return window_length(self.npre, self.npost)

    # -- batch -----------------------------------------------------------------------------
    def windows(self, data: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Preprocessed flattened windows of a T×C recording and their anchors."""
        prepared = self.preprocessing.prepare(self._check(data))
        return self.preprocessing.windows(prepared, self.channel_indices, self.npre, self.npost)

    def score_windows(self, X: np.ndarray) -> np.ndarray:
        """Decision values of preprocessed windows (one batched product)."""
        return decision_scores(self.kind, self.params, X)

    def scan(self, data: np.ndarray) -> np.ndarray:
        """Score at every sample of a T×C recording; NaN where no window ends yet."""
        X, anchors = self.windows(data)
        scores = np.full(data.shape[0], np.nan)
        if anchors.size:
            scores[anchors + self.npost] = self.score_windows(X)
        return scores

    # -- streaming -------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the stream: the next :meth:`push` is the recording's first sample."""
        self._ring.fill(0.0)
        self._baseline_rows.fill(0.0)
        self._offset: np.ndarray | None = None
        self._count = 0
        if self._stream is not None:
            self._stream.reset()

    def push(self, sample: np.ndarray) -> float | None:
        """Feed one sample (C values); the score of the window ending here, or None."""
        if (type(sample) is np.ndarray and sample.dtype == np.float64
                and sample.shape == self._sample_shape):
            x = self._x
            np.take(sample, self._index, out=x, mode="clip")  # indices are valid: no checks
        else:
            x = self._values(sample)
        stream = self._stream
        if stream is None:
            stream = self._stream = _build_stream(self)
        n, length = self._count, self._length
        self._count = n + 1
        pos = n % length
        row = self._rows[pos]
        if self._offset is not None:  # baseline known: preprocess the sample on arrival
            np.subtract(x, self._offset, out=row)
            np.multiply(row, self._scale, out=row)
            np.copyto(self._rows[pos + length], row)
            stream.feed(row, n)
        elif self._by_baseline:  # raw samples until the baseline is complete
            np.copyto(row, x)
            np.copyto(self._rows[pos + length], row)
            b = self._baseline_rows.shape[0]
            if n < b:
                self._baseline_rows[n] = x
            if n + 1 < b:
                return None
            self._offset = baseline_mean(self._baseline_rows, b)
            ring = self._ring  # what the ring holds so far, preprocessed as scan does it
            np.subtract(ring, self._offset, out=ring)
            np.multiply(ring, self._scale, out=ring)
            stream.start(n)
        else:  # offset "window": scaled here, the window's mean removed when scored
            np.multiply(x, self._scale, out=row)
            np.copyto(self._rows[pos + length], row)
        if n + 1 < length:
            return None
        return stream.score((n + 1) % length, n)

    def _values(self, sample) -> np.ndarray:
        values = np.asarray(sample, dtype=np.float64).reshape(-1)
        if values.shape != self._sample_shape:
            raise ValueError(
                f"expected a sample of {self._sample_shape[0]} values "
                f"({', '.join(self.dataset_channels)}), got {values.shape[0]}"
            )
        return values[self._index]

    # -- detections ------------------------------------------------------------------------
    def detect(self, data: np.ndarray, mode: str = "first", refractory: int | None = None):
        """Sample indices where the detector fires (see :func:`detections`)."""
        return detections(self.scan(data), self.threshold, mode, refractory or self.window_length)

    def _check(self, data: np.ndarray) -> np.ndarray:
        data = np.asarray(data, dtype=np.float64)
        if data.ndim != 2 or data.shape[1] != len(self.dataset_channels):
            raise ValueError(
                f"expected a T×{len(self.dataset_channels)} array "
                f"({', '.join(self.dataset_channels)}), got shape {data.shape}"
            )
        return data


_ARGUMENTS = ("kind", "params", "dataset_channels", "channel_indices", "npre", "npost",
              "preprocessing", "sample_rate_hz", "threshold")


def detections(scores: np.ndarray, threshold: float, mode: str, refractory: int) -> np.ndarray:
    """Samples where ``scores`` exceed ``threshold``.

    Mode ``first`` keeps only the first (the guarded motion stops there); ``continuous``
    keeps every one, skipping ``refractory`` samples after each (SPEC §3).
    """
    above = np.flatnonzero(np.nan_to_num(scores, nan=-np.inf) > threshold)
    if mode == "first":
        return above[:1]
    if mode != "continuous":
        raise ValueError(f"unknown replay mode {mode!r}")
    kept: list[int] = []
    next_allowed = -1
    for s in above:  # a loop over detections only, never over samples
        if s >= next_allowed:
            kept.append(int(s))
            next_allowed = s + refractory
    return np.asarray(kept, dtype=np.int64)


# -- streaming scorers ---------------------------------------------------------------------
class _Unsupported(Exception):
    """Parameters a fast scorer cannot take; the generic scorer handles them (or fails
    exactly as :meth:`Detector.score_windows` does)."""


def _scalar(value) -> float:
    return float(np.asarray(value, dtype=np.float64).reshape(-1)[0])


def _time_major(index: np.ndarray, length: int, width: int) -> np.ndarray:
    """Positions in the time-major ring window of features ``k·L + j`` (channel k, time j)."""
    return (index % length) * width + index // length


class _Stream:
    """Scores the window that ends at the latest sample, reading the detector's ring.

    Windows of the ring are time-major (L × C, row = sample); the scorers' parameters are
    permuted to that layout once. With the ``window`` offset the window's mean is removed
    into a preallocated buffer first.
    """

    def __init__(self, det: Detector) -> None:
        self.length, self.width = length, width = det._length, len(det._select)
        ring = det._ring
        flat = ring.reshape(-1)
        self._win2d = [ring[s : s + length] for s in range(length)]
        self._flat = [flat[s * width : (s + length) * width] for s in range(length)]
        self._centre = det.preprocessing.offset == "window"
        self._mean = np.zeros(width)
        self._centred = np.zeros((length, width))
        self._centred_flat = self._centred.reshape(-1)

    def reset(self) -> None:
        """Forget per-stream state (none for window scorers)."""

    def feed(self, row: np.ndarray, n: int) -> None:
        """Sample ``n``, preprocessed (``baseline`` offset only); stateless scorers ignore it."""

    def start(self, n: int) -> None:
        """The baseline became known at sample ``n``; the ring is preprocessed up to it."""

    def window(self, start: int) -> tuple[np.ndarray, np.ndarray]:
        """The window starting at ring row ``start``: (L × C, and the same flattened)."""
        win = self._win2d[start]
        if not self._centre:
            return win, self._flat[start]
        np.add.reduce(win, axis=0, out=self._mean)
        np.divide(self._mean, self.length, out=self._mean)
        np.subtract(win, self._mean, out=self._centred)
        return self._centred, self._centred_flat

    def score(self, start: int, n: int) -> float:
        raise NotImplementedError


class _Generic(_Stream):
    """Any kind: the window re-flattened channel by channel, scored by decision_scores."""

    def __init__(self, det: Detector) -> None:
        super().__init__(det)
        self._kind, self._params = det.kind, det.params

    def score(self, start: int, n: int) -> float:
        win, _ = self.window(start)
        return float(decision_scores(self._kind, self._params, win.T.reshape(1, -1))[0])


class _Linear(_Stream):
    """wᵀx + b (LS, primal SVM): one dot product with the time-major coefficients."""

    def __init__(self, det: Detector) -> None:
        super().__init__(det)
        coef = np.asarray(det.params["coef"], dtype=np.float64)
        if coef.shape != (self.length * self.width,):
            raise _Unsupported
        self._coef = np.ascontiguousarray(coef.reshape(self.width, self.length).T).reshape(-1)
        self._intercept = _scalar(det.params["intercept"])

    def score(self, start: int, n: int) -> float:
        _, flat = self.window(start)
        return float(np.dot(flat, self._coef) + self._intercept)


class _Stumps(_Stream):
    """Σ α_m h_m(x) over threshold stumps, on the stumps' features gathered from the ring."""

    def __init__(self, det: Detector) -> None:
        super().__init__(det)
        p = det.params
        feature = np.asarray(p["feature"]).reshape(-1)
        d = self.length * self.width
        if feature.dtype.kind not in "iu" or not ((feature >= 0) & (feature < d)).all():
            raise _Unsupported
        self._feature = _time_major(feature.astype(np.intp), self.length, self.width)
        self._threshold = np.asarray(p["threshold"], dtype=np.float64).reshape(-1)
        polarity = np.asarray(p["polarity"], dtype=np.float64).reshape(-1)
        self._alpha = np.asarray(p["alpha"], dtype=np.float64).reshape(-1)
        if not (self._threshold.size == polarity.size == self._alpha.size == feature.size):
            raise _Unsupported
        self._up, self._down = polarity * 1.0, polarity * -1.0  # the votes, as scan forms them
        self._values = np.zeros(feature.size)
        self._above = np.zeros(feature.size, dtype=bool)
        self._votes = np.zeros(feature.size)

    def score(self, start: int, n: int) -> float:
        _, flat = self.window(start)
        np.take(flat, self._feature, out=self._values, mode="clip")
        np.greater(self._values, self._threshold, out=self._above)
        np.copyto(self._votes, self._down)
        np.copyto(self._votes, self._up, where=self._above)
        return float(np.dot(self._votes, self._alpha))


class _Kernel(_Stream):
    """Σ α_i y_i exp(−‖x − x_i‖²/l) + b over time-major support vectors; ‖x_i‖² precomputed."""

    def __init__(self, det: Detector) -> None:
        super().__init__(det)
        p = det.params
        sv = np.asarray(p["support_vectors"], dtype=np.float64)
        if sv.ndim != 2 or sv.shape[1] != self.length * self.width:
            raise _Unsupported
        m = sv.shape[0]
        self._sv = np.ascontiguousarray(
            sv.reshape(m, self.width, self.length).transpose(0, 2, 1)).reshape(m, -1)
        self._sv_sq = (sv * sv).sum(axis=1)  # as gaussian_kernel computes it
        self._dual = np.asarray(p["dual_coef"], dtype=np.float64).reshape(-1)
        if self._dual.size != m:
            raise _Unsupported
        self._neg_l = -_scalar(p["length_scale"])
        self._intercept = _scalar(p["intercept"])
        self._cross = np.zeros(m)
        self._sq = np.zeros(m)

    def score(self, start: int, n: int) -> float:
        _, x = self.window(start)
        sq, cross = self._sq, self._cross
        np.dot(self._sv, x, out=cross)
        np.add(self._sv_sq, np.dot(x, x), out=sq)  # ‖x‖² + ‖x_i‖² − 2 x·x_i, as scan does
        np.multiply(cross, 2.0, out=cross)
        np.subtract(sq, cross, out=sq)
        np.maximum(sq, 0.0, out=sq)
        np.divide(sq, self._neg_l, out=sq)  # −sq / l
        np.exp(sq, out=sq)
        return float(np.dot(sq, self._dual) + self._intercept)


class _Elman(_Stream):
    """The Elman RNN (K eqs. 1–3): h(1) = tanh(b + U x(1)), h(t) = tanh(b + W h(t−1) + U x(t)).

    ``baseline`` offset: a sample's input U x + b is the same in every window holding it,
    so the L windows in flight advance together — row ``s mod L`` of ``states`` is the
    hidden state of the window that started at sample ``s``; each push zeroes the row of
    the window starting now (h(0) = 0 makes its first step eq. 1) and takes one batched
    step; the row that has seen L samples is scored. ``window`` offset: the inputs depend on
    the window's own mean, so each push runs the window's recurrence, two numpy calls a
    step: ``[W | U | b]`` times the segment ``[h(t−1), x(t), 1]`` of a preallocated array
    in which x(t) and the constant 1 sit between successive hidden states.
    """

    def __init__(self, det: Detector) -> None:
        super().__init__(det)
        p = det.params
        U, W = np.asarray(p["U"], dtype=np.float64), np.asarray(p["W"], dtype=np.float64)
        b = np.asarray(p["b"], dtype=np.float64).reshape(-1)
        V, c = np.asarray(p["V"], dtype=np.float64), np.asarray(p["c"], dtype=np.float64)
        if U.ndim != 2 or U.shape[1] != self.width or not np.isfinite(W).all():
            raise _Unsupported
        h = U.shape[0]
        if W.shape != (h, h) or b.shape != (h,) or V.shape != (2, h) or c.reshape(-1).shape != (2,):
            raise _Unsupported
        self._U, self._WT, self._b = U, np.ascontiguousarray(W.T), b
        self._V, self._c = V, c.reshape(-1)
        self._o = np.zeros(2)
        length, width = self.length, self.width
        self._incremental = det.preprocessing.offset == "baseline"
        self._ring_rows = det._rows
        # baseline offset: the hidden states of the windows in flight
        self._states = np.zeros((length, h))
        self._state_rows = list(self._states)
        self._pre = np.zeros((length, h))
        self._input = np.zeros(h)
        # window offset: segments [h(t−1), x(t), 1] laid end to end, then h(L)
        seg = h + width + 1
        self._M = np.ascontiguousarray(np.hstack([W, U, b[:, None]]))
        self._G = np.zeros(length * seg + h)
        G2 = self._G[: length * seg].reshape(length, seg)
        G2[:, h + width] = 1.0
        self._x_slots = G2[:, h : h + width]
        G = self._G
        self._steps = [(G[t * seg : (t + 1) * seg], G[(t + 1) * seg : (t + 1) * seg + h])
                       for t in range(length)]
        self._last = self._G[length * seg :]
        self._tmp = np.zeros(h)

    def reset(self) -> None:
        self._states.fill(0.0)

    def feed(self, row: np.ndarray, n: int) -> None:
        np.dot(self._U, row, out=self._input)
        np.add(self._input, self._b, out=self._input)
        self._state_rows[n % self.length].fill(0.0)
        np.dot(self._states, self._WT, out=self._pre)
        np.add(self._pre, self._input, out=self._pre)
        np.tanh(self._pre, out=self._states)

    def start(self, n: int) -> None:
        """Replay the windows in flight from the (now preprocessed) ring."""
        self._states.fill(0.0)
        for m in range(max(0, n - self.length + 1), n + 1):
            self.feed(self._ring_rows[m % self.length], m)

    def score(self, start: int, n: int) -> float:
        if self._incremental:
            h = self._state_rows[(n + 1) % self.length]
        else:
            win, _ = self.window(start)
            np.copyto(self._x_slots, win)
            tmp, step, tanh = self._tmp, self._M.dot, np.tanh  # bound: ~0.15 µs less a step
            for segment, h_next in self._steps:
                step(segment, tmp)
                tanh(tmp, h_next)
            h = self._last
        o = self._o
        np.dot(self._V, h, out=o)
        np.add(o, self._c, out=o)
        return float(o[0] - o[1])


_STREAMS: dict[str, type[_Stream]] = {
    "ls": _Linear, "primal_svm": _Linear, "boost": _Stumps, "dual_svm": _Kernel, "rnn": _Elman,
}


def _build_stream(det: Detector) -> _Stream:
    cls = _STREAMS.get(det.kind, _Generic)
    try:
        return cls(det)
    except (_Unsupported, KeyError, TypeError, ValueError):
        return _Generic(det)


# -- latency -------------------------------------------------------------------------------
@functools.cache
def machine_info() -> str:
    """CPU model, core count, OS, Python and numpy versions: where a latency was measured."""
    model = platform.processor() or platform.machine() or "unknown CPU"
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            model = next(line.split(":", 1)[1].strip() for line in f
                         if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return (f"{model}, {os.cpu_count()} cores, {platform.system()} {platform.machine()}, "
            f"Python {platform.python_version()}, numpy {np.__version__}")


def push_times(
    detector: Detector, samples: np.ndarray | None = None, n: int = 5000
) -> np.ndarray:
    """Nanoseconds of ``n`` :meth:`Detector.push` calls, each returning a score.

    The stream is first warmed up until windows are scored (plus 200 samples); ``samples``
    (T×C raw samples, cycled when shorter) default to unit noise in preprocessed units.
    The detector's stream state is reset afterwards.
    """
    n = int(n)
    if n < 1:
        raise ValueError("n must be ≥ 1")
    prep = detector.preprocessing
    first = max(detector.window_length, prep.baseline_samples if prep.offset == "baseline" else 0)
    warmup = first + 200
    if samples is None:
        scale = detector.preprocessing.scale
        noise = np.random.default_rng(0).standard_normal((warmup + n, scale.size))
        samples = noise / np.where(scale > 0, scale, 1.0)
    samples = detector._check(samples)
    if samples.shape[0] == 0:
        raise ValueError("no samples to push")
    rows = list(np.ascontiguousarray(samples))
    m = len(rows)
    times = np.zeros(n, dtype=np.int64)
    clock, push = time.perf_counter_ns, detector.push
    detector.reset()
    try:
        for i in range(warmup):
            push(rows[i % m])
        for i in range(n):
            row = rows[(warmup + i) % m]
            t0 = clock()
            push(row)
            times[i] = clock() - t0
    finally:
        detector.reset()
    return times


def measure_latency(
    detector: Detector, samples: np.ndarray | None = None, n: int = 5000
) -> dict:
    """Per-sample latency of :meth:`Detector.push` on this machine, for the bundle manifest.

    ``{"push_p50_us", "push_p99_us", "samples": n, "machine"}``; see :func:`push_times`
    (a fraction of a second for the default n; the detector is reset afterwards).
    """
    times = push_times(detector, samples, n) / 1000.0
    p50, p99 = np.percentile(times, [50, 99])
    return {
        "push_p50_us": round(float(p50), 2),
        "push_p99_us": round(float(p99), 2),
        "samples": int(n),
        "machine": machine_info(),
    }
