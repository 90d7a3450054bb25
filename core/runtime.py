"""The real-time detector of a Transient bundle: numpy and the standard library only.

This one module is the runtime of training, evaluation, the server and the bundle: the
bundle's ``transient_runtime.py`` is this file, copied byte for byte. It must therefore
import nothing but numpy and the standard library (no package-relative imports).

- :func:`load` reads a bundle (the zip, or the folder it was unzipped into) and returns a
  :class:`Detector`; :func:`read_csv` reads a CSV whose header row names the channels.
- :meth:`Detector.scan` scores a whole recording (one batched decision function);
  :meth:`Detector.detect` returns its detection samples; :meth:`Detector.push` feeds one
  sample and returns True once per detection; :meth:`Detector.score_sample` feeds one
  sample and returns the score of the window ending there.
- A score at sample ``s`` belongs to the window anchored at ``s − npost``. A window holds
  samples ``a−npre … a+npost`` of the detector's channels, flattened channel by channel.
- Preprocessing: offset removal (``baseline``: each channel's mean over the first
  ``baseline_samples`` of the recording, causal; ``window``: each channel's mean over the
  window) and one prescale factor per channel (Stolt et al. III-B).
- Decision functions (> threshold ⇒ transient): linear wᵀx + b (LS eq. 5, primal SVM
  eq. 6), discrete AdaBoost over stumps (III-E-3), Gaussian-kernel SVM (eq. 8) and the
  Elman RNN (Karlsson et al. eqs. 1–4; the score is o1 − o2).
- Triggering (:class:`Trigger`, shared by :meth:`Detector.push`, :meth:`Detector.detect`
  and the job's stream replay through :func:`detections`): a score above the decision
  threshold fires unless it falls within the arming time after the stream's start, within
  the refractory period after the previous detection, or after the first detection in
  mode ``first`` (latched until :meth:`Detector.reset`).

Streaming keeps the last window of preprocessed samples in a preallocated ring (every
sample written twice, so the window is always one contiguous slice) and scores it with a
small per-kind scorer whose parameters were permuted once to the ring's time-major layout;
a push allocates almost nothing and makes a fixed handful of numpy calls. The Elman RNN
with the ``baseline`` offset carries the hidden state of every window in flight (one
batched recurrence step per sample instead of a whole window's recurrence). Streamed scores
equal :meth:`Detector.scan`'s up to floating-point rounding (the sums run in another
order). :func:`measure_latency` times :meth:`Detector.push` for the bundle's manifest.
"""

from __future__ import annotations

import csv
import functools
import io
import json
import os
import platform
import time
import zipfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

FORMAT = "transient-bundle/1"
MAX_MEMBER_BYTES = 256 * 1024 * 1024
REPLAY_MODES = ("first", "continuous")
OFFSETS = ("baseline", "window")
KINDS = ("ls", "boost", "primal_svm", "dual_svm", "rnn")


# -- windows (SPEC §3) ---------------------------------------------------------------------
def window_length(npre: int, npost: int) -> int:
    """Samples per channel in a window: npre + 1 + npost."""
    return int(npre) + 1 + int(npost)


def anchor_range(n_samples: int, npre: int, npost: int, first_end: int = 0) -> tuple[int, int]:
    """Half-open range ``[start, stop)`` of anchors whose window fits in the recording.

    ``first_end`` is the first sample a window may end on (the causal baseline is known
    only from sample ``baseline_samples − 1`` on).
    """
    start = max(int(npre), int(first_end) - int(npost))
    stop = max(start, int(n_samples) - int(npost))
    return start, stop


def window_view(signal: np.ndarray, npre: int, npost: int) -> np.ndarray:
    """Read-only strided view (A, C, L) of every window of a T×C signal; row i ↔ anchor npre+i."""
    length = window_length(npre, npost)
    if signal.shape[0] < length:
        return np.empty((0, signal.shape[1], length), dtype=signal.dtype)
    return sliding_window_view(signal, length, axis=0)


def flatten(windows: np.ndarray) -> np.ndarray:
    """(A, C, L) windows → (A, C·L) rows flattened channel by channel (one copy)."""
    return windows.reshape(windows.shape[0], -1)


def remove_window_mean(windows: np.ndarray) -> np.ndarray:
    """Subtract each channel's mean over the window (offset removal ``window``)."""
    return windows - windows.mean(axis=2, keepdims=True)


# -- preprocessing (Stolt et al. III-B) ----------------------------------------------------
def baseline_mean(data: np.ndarray, baseline_samples: int) -> np.ndarray:
    """Each channel's mean over the first ``baseline_samples`` samples."""
    return data[:baseline_samples].mean(axis=0)


@dataclass(frozen=True, eq=False)
class Preprocessing:
    """Fitted preprocessing: offset mode, baseline length and one scale per dataset channel."""

    offset: str
    baseline_samples: int
    scale: np.ndarray

    def __post_init__(self) -> None:
        if self.offset not in OFFSETS:
            raise ValueError(f"offset must be one of {OFFSETS}, got {self.offset!r}")
        if self.baseline_samples < 1:
            raise ValueError("baseline_samples must be ≥ 1")
        scale = np.asarray(self.scale, dtype=np.float64).copy()
        scale.setflags(write=False)
        object.__setattr__(self, "scale", scale)
        object.__setattr__(self, "baseline_samples", int(self.baseline_samples))

    @property
    def first_end(self) -> int:
        """The first sample a window may end on (causality of the baseline)."""
        return self.baseline_samples - 1 if self.offset == "baseline" else 0

    def prepare(self, data: np.ndarray) -> np.ndarray:
        """The recording's T×C signal with the baseline removed (mode ``baseline``) and scaled."""
        if self.offset == "baseline":
            return (data - baseline_mean(data, self.baseline_samples)) * self.scale
        return data * self.scale

    def windows(
        self, prepared: np.ndarray, channels: Sequence[int], npre: int, npost: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Flattened windows (A × C'·L) of a prepared signal and their anchors (A,)."""
        start, stop = anchor_range(prepared.shape[0], npre, npost, self.first_end)
        view = window_view(prepared[:, list(channels)], npre, npost)[start - npre : stop - npre]
        if self.offset == "window":
            view = remove_window_mean(view)
        return flatten(view), np.arange(start, stop, dtype=np.int64)

    def subset(self, channels: Sequence[int]) -> Preprocessing:
        """The same preprocessing for the columns ``channels`` only (offsets are per channel)."""
        return Preprocessing(self.offset, self.baseline_samples, self.scale[list(channels)])

    def to_dict(self) -> dict:
        return {
            "offset": self.offset,
            "baseline_samples": self.baseline_samples,
            "scale": [float(s) for s in self.scale],
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Preprocessing:
        return cls(d["offset"], int(d["baseline_samples"]), np.asarray(d["scale"], dtype=float))


# -- decision functions --------------------------------------------------------------------
Params = Mapping[str, np.ndarray]


def linear_scores(params: Params, X: np.ndarray) -> np.ndarray:
    """y(x) = wᵀx + b (S eq. 2), for LS (eq. 5) and the primal SVM (eq. 6)."""
    return X @ params["coef"] + params["intercept"]


def stump_scores(params: Params, X: np.ndarray) -> np.ndarray:
    """Σ_m α_m h_m(x), h_m(x) = s_m if x[f_m] > θ_m else −s_m (discrete AdaBoost, S III-E-3)."""
    above = X[:, params["feature"]] > params["threshold"]
    votes = np.where(above, 1.0, -1.0) * params["polarity"]
    return votes @ params["alpha"]


def gaussian_kernel(A: np.ndarray, B: np.ndarray, length_scale: float) -> np.ndarray:
    """k(x, z) = exp(−‖x − z‖² / l), the kernel of S Sec. III-E-2, for all row pairs."""
    sq = (A * A).sum(axis=1)[:, None] + (B * B).sum(axis=1)[None, :] - 2.0 * (A @ B.T)
    np.maximum(sq, 0.0, out=sq)
    return np.exp(-sq / length_scale)


def kernel_scores(params: Params, X: np.ndarray) -> np.ndarray:
    """y(x) = Σ_i α_i y_i k(x, x_i) + b over the support vectors (S eq. 8)."""
    K = gaussian_kernel(X, params["support_vectors"], float(params["length_scale"]))
    return K @ params["dual_coef"] + params["intercept"]


def elman_logits(params: Params, X: np.ndarray) -> np.ndarray:
    """Output o(T) of the Elman RNN (K eqs. 1–3) for flattened windows; shape (n, 2).

    h(1) = tanh(b + U x(1)); h(t) = tanh(b + W h(t−1) + U x(t)); o(T) = c + V h(T).
    """
    U, W, b = params["U"], params["W"], params["b"]
    n_channels = U.shape[1]
    n_steps = X.shape[1] // n_channels
    if n_steps < 1 or n_steps * n_channels != X.shape[1]:
        raise ValueError(f"windows of {X.shape[1]} values do not split into {n_channels} channels")
    seq = X.reshape(X.shape[0], n_channels, n_steps)  # (n, C, L); explicit L: n may be 0
    inputs = np.einsum("ncl,hc->lnh", seq, U) + b  # U x(t) + b for every t at once
    h = np.tanh(inputs[0])
    for t in range(1, inputs.shape[0]):
        # einsum, not BLAS: for tall-skinny (n × nch)·(nch × nch) products it is ~8× faster
        h = np.tanh(inputs[t] + np.einsum("nk,hk->nh", h, W))
    return h @ params["V"].T + params["c"]


def elman_scores(params: Params, X: np.ndarray) -> np.ndarray:
    """o1 − o2: the log-odds of ŷ1 against ŷ2 (K eq. 4); > 0 exactly when ŷ1 > 0.5."""
    logits = elman_logits(params, X)
    return logits[:, 0] - logits[:, 1]


_SCORERS: dict[str, Callable[[Params, np.ndarray], np.ndarray]] = {
    "ls": linear_scores,
    "primal_svm": linear_scores,
    "boost": stump_scores,
    "dual_svm": kernel_scores,
    "rnn": elman_scores,
}


def decision_scores(kind: str, params: Params, X: np.ndarray) -> np.ndarray:
    """Scores of the windows ``X`` (n × D) for a classifier of ``kind`` with ``params``."""
    try:
        scorer = _SCORERS[kind]
    except KeyError:
        raise ValueError(f"unknown classifier kind {kind!r}; known: {', '.join(KINDS)}") from None
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2:
        raise ValueError(f"windows must be 2-D (n × D), got shape {X.shape}")
    return np.asarray(scorer(params, X), dtype=np.float64)


# -- triggering (SPEC §3 stream replay, §4 push) --------------------------------------------
class Trigger:
    """Which scores above the threshold count as detections, sample by sample.

    Sample ``n`` (0 = the stream's first) is admitted when ``n ≥ arming`` (samples), when
    at least ``refractory`` samples have passed since the previous detection, and — in
    mode ``first`` — when there was no detection yet (latched until :meth:`reset`).
    """

    __slots__ = ("_first", "_latched", "_next", "arming", "mode", "refractory")

    def __init__(self, mode: str, refractory: int, arming: int = 0) -> None:
        if mode not in REPLAY_MODES:
            raise ValueError(f"unknown replay mode {mode!r}; known: {', '.join(REPLAY_MODES)}")
        if int(refractory) < 1 or int(arming) < 0:
            raise ValueError("refractory must be ≥ 1 and arming ≥ 0 samples")
        self.mode, self.refractory, self.arming = mode, int(refractory), int(arming)
        self._first = mode == "first"
        self.reset()

    def reset(self) -> None:
        """A new stream: armed after ``arming`` samples, nothing latched."""
        self._next = self.arming
        self._latched = False

    def admit(self, n: int) -> bool:
        """Sample ``n`` scored above the threshold: True when it counts as a detection."""
        if self._latched or n < self._next:
            return False
        self._next = n + self.refractory
        self._latched = self._first
        return True


def detections(
    scores: np.ndarray, threshold: float, mode: str, refractory: int, arming: int = 0
) -> np.ndarray:
    """Samples where ``scores`` (one per sample, NaN before a window) trigger (:class:`Trigger`).

    Mode ``first`` keeps only the first (the guarded motion stops there); ``continuous``
    keeps every one, skipping ``refractory`` samples after each; none before ``arming``.
    """
    trigger = Trigger(mode, refractory, arming)
    above = np.flatnonzero(np.nan_to_num(scores, nan=-np.inf) > threshold)
    # a loop over the samples above the threshold only, never over every sample
    kept = [int(s) for s in above if trigger.admit(int(s))]
    return np.asarray(kept, dtype=np.int64)


def arming_samples(arming_s: float, sample_rate_hz: float) -> int:
    """The samples before a detection may count: ``round(arming_s · sample_rate_hz)``."""
    return round(float(arming_s) * float(sample_rate_hz))


# -- the detector --------------------------------------------------------------------------
class Detector:
    """A trained detector: classifier parameters, preprocessing, window geometry, trigger.

    ``channel_indices`` select the detector's channels (:attr:`channels`) among
    ``dataset_channels``; ``preprocessing.scale`` holds one factor per dataset channel.
    Recordings and samples may hold every dataset channel (in ``dataset_channels`` order),
    only the detector's channels (in :attr:`channels` order), or be given by channel name
    (a mapping, a structured array or a CSV row; other names are ignored). The trigger:
    ``threshold``, ``mode`` (``first``/``continuous``), ``refractory`` (samples; default
    the window length) and ``arming_s`` (seconds from the stream's start, default 0).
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
        mode: str = "first",
        refractory: int | None = None,
        arming_s: float = 0.0,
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
        self.mode = mode
        self.refractory = int(refractory) if refractory else self.window_length
        self.arming_s = float(arming_s)
        self.arming = arming_samples(self.arming_s, self.sample_rate_hz)
        self._trigger = Trigger(self.mode, self.refractory, self.arming)
        self._select = list(self.channel_indices)
        self._own = preprocessing.subset(self._select)  # for the detector's columns alone
        self._scale = self._own.scale
        # streaming buffers, allocated once: the ring of the last window, twice over
        length, width = self.window_length, len(self._select)
        self._length = length
        self._index = np.asarray(self._select, dtype=np.intp)
        self._sample_shape = (len(self.dataset_channels),)
        self._own_shape = (width,)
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
                  "offset": self._offset, "count": self._count,
                  "trigger": (self._trigger._next, self._trigger._latched)}
        return {"arguments": args, "stream": stream}

    def __setstate__(self, state: dict) -> None:
        self.__init__(**state["arguments"])
        stream = state["stream"]
        self._ring[...] = stream["ring"]
        self._baseline_rows[...] = stream["baseline_rows"]
        self._offset, self._count = stream["offset"], stream["count"]
        self._trigger._next, self._trigger._latched = stream["trigger"]
        if self._offset is not None and self._count:  # the RNN's windows in flight
            self._stream = _build_stream(self)
            self._stream.start(self._count - 1)

    @property
    def channels(self) -> tuple[str, ...]:
        """The channels the detector reads, in the order of its windows."""
        return tuple(self.dataset_channels[i] for i in self.channel_indices)

    @property
    def window_length(self) -> int:
        return window_length(self.npre, self.npost)

    # -- batch -----------------------------------------------------------------------------
    def columns(self, data: Any) -> np.ndarray:
        """A recording as T × len(:attr:`channels`) floats, the detector's channels in order.

        ``data``: a T × len(dataset_channels) array, a T × len(channels) array, or columns
        by channel name (a mapping of name → samples, or a structured array).
        """
        names = _field_names(data)
        if names is not None:
            return np.column_stack([np.asarray(data[c], dtype=np.float64).reshape(-1)
                                    for c in self._named(names)]).reshape(-1, len(self._select))
        data = np.asarray(data, dtype=np.float64)
        if data.ndim == 2 and data.shape[1] == len(self.dataset_channels):
            return data[:, self._select]
        if data.ndim == 2 and data.shape[1] == len(self._select):
            return data
        raise ValueError(
            f"expected a T×{len(self.dataset_channels)} array "
            f"({', '.join(self.dataset_channels)}) or a T×{len(self._select)} array of the "
            f"detector's channels ({', '.join(self.channels)}), got shape {data.shape}"
        )

    def windows(self, data: Any) -> tuple[np.ndarray, np.ndarray]:
        """Preprocessed flattened windows of a recording (see :meth:`columns`), anchors."""
        own = self._own
        return own.windows(own.prepare(self.columns(data)), range(len(self._select)),
                           self.npre, self.npost)

    def score_windows(self, X: np.ndarray) -> np.ndarray:
        """Decision values of preprocessed windows (one batched product)."""
        return decision_scores(self.kind, self.params, X)

    def scan(self, data: Any) -> np.ndarray:
        """Score at every sample of a recording (see :meth:`columns`); NaN before a window."""
        X, anchors = self.windows(data)
        scores = np.full(self._n_samples(data), np.nan)
        if anchors.size:
            scores[anchors + self.npost] = self.score_windows(X)
        return scores

    def detect(self, data: Any, mode: str | None = None,
               refractory: int | None = None) -> np.ndarray:
        """The samples where the detector triggers on a whole recording (:func:`detections`
        with the detector's threshold, refractory period, arming and mode unless given)."""
        return detections(self.scan(data), self.threshold, mode or self.mode,
                          refractory or self.refractory, self.arming)

    # -- streaming -------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the stream: the next sample is a recording's first (and unlatch)."""
        self._ring.fill(0.0)
        self._baseline_rows.fill(0.0)
        self._offset: np.ndarray | None = None
        self._count = 0
        self._trigger.reset()
        if self._stream is not None:
            self._stream.reset()

    def push(self, sample: Any) -> bool:
        """Feed one sample; True when it triggers a detection (once per detection, as the
        stream replay counts them: threshold, arming, refractory period, mode)."""
        score = self.score_sample(sample)
        return score is not None and score > self.threshold and self._trigger.admit(
            self._count - 1)

    def score_sample(self, sample: Any) -> float | None:
        """Feed one sample; the score of the window ending here, or None before a window."""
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

    def _values(self, sample: Any) -> np.ndarray:
        """The sample's values of the detector's channels, in order (fast path first)."""
        x = self._x
        if type(sample) is np.ndarray and sample.dtype == np.float64:
            if sample.shape == self._sample_shape:
                np.take(sample, self._index, out=x, mode="clip")  # indices are valid
                return x
            if sample.shape == self._own_shape:
                np.copyto(x, sample)
                return x
        names = _field_names(sample)
        if names is not None:
            x[...] = [float(sample[c]) for c in self._named(names)]
            return x
        values = np.asarray(sample, dtype=np.float64).reshape(-1)
        if values.shape == self._sample_shape:
            return values[self._index]
        if values.shape == self._own_shape:
            return values
        raise ValueError(
            f"expected a sample of {self._sample_shape[0]} values "
            f"({', '.join(self.dataset_channels)}) or of the detector's {len(self._select)} "
            f"channels ({', '.join(self.channels)}), got {values.shape[0]}"
        )

    def _named(self, names: Sequence[str]) -> tuple[str, ...]:
        missing = [c for c in self.channels if c not in names]
        if missing:
            raise ValueError(f"missing the detector's channels {missing}; got {list(names)}")
        return self.channels

    def _n_samples(self, data: Any) -> int:
        names = _field_names(data)
        if names is not None:
            return int(np.asarray(data[self.channels[0]]).reshape(-1).shape[0])
        return int(np.asarray(data).shape[0])


_ARGUMENTS = ("kind", "params", "dataset_channels", "channel_indices", "npre", "npost",
              "preprocessing", "sample_rate_hz", "threshold", "mode", "refractory", "arming_s")


def _field_names(data: Any) -> tuple[str, ...] | None:
    """Channel names of a recording or sample given by name, else None (a plain array)."""
    if isinstance(data, Mapping):
        return tuple(str(k) for k in data.keys())
    names = getattr(getattr(data, "dtype", None), "names", None)
    if names:
        return tuple(names)
    return None


# -- bundles -------------------------------------------------------------------------------
class BundleError(ValueError):
    """A file that is not a valid Transient bundle; the message says what is wrong."""


def load_npz(payload: bytes) -> dict[str, np.ndarray]:
    """Arrays of an ``.npz`` payload, refusing pickled objects."""
    try:
        with np.load(io.BytesIO(payload), allow_pickle=False) as npz:
            return {name: npz[name] for name in npz.files}
    except (ValueError, OSError, zipfile.BadZipFile) as exc:
        raise BundleError(f"unreadable array archive: {exc}") from None


def trigger_settings(manifest: Mapping[str, Any]) -> dict[str, Any]:
    """``threshold``, ``mode``, ``refractory`` and ``arming_s`` of a manifest (bundles
    made before the ``trigger`` entry: from ``decision_threshold`` and ``replay``)."""
    trigger = manifest.get("trigger")
    if trigger:
        return {"threshold": trigger["threshold"], "mode": trigger["mode"],
                "refractory": trigger["refractory"], "arming_s": trigger.get("arming_s", 0.0)}
    replay = manifest.get("replay") or {}
    return {"threshold": manifest["decision_threshold"], "mode": replay.get("mode", "first"),
            "refractory": replay.get("refractory"), "arming_s": replay.get("arming_s", 0.0)}


def detector_from_manifest(manifest: Mapping[str, Any], params: Mapping) -> Detector:
    """The detector a manifest describes, given the classifier's parameters."""
    return Detector(
        kind=manifest["kind"],
        params=params,
        dataset_channels=manifest["dataset_channels"],
        channel_indices=manifest["channel_indices"],
        npre=manifest["npre"],
        npost=manifest["npost"],
        preprocessing=Preprocessing.from_dict(manifest["preprocessing"]),
        sample_rate_hz=manifest["sample_rate_hz"],
        **trigger_settings(manifest),
    )


def _read_members(source: str | Path | bytes | BinaryIO, names: Sequence[str]) -> list[bytes]:
    if isinstance(source, str | Path) and Path(source).is_dir():
        out = []
        for name in names:
            path = Path(source) / name
            if not path.is_file():
                raise BundleError(f"bundle has no {name}")
            if path.stat().st_size > MAX_MEMBER_BYTES:
                raise BundleError(f"{name} is larger than {MAX_MEMBER_BYTES} bytes")
            out.append(path.read_bytes())
        return out
    if isinstance(source, bytes):
        source = io.BytesIO(source)
    with zipfile.ZipFile(source) as zf:
        out = []
        for name in names:
            try:
                info = zf.getinfo(name)
            except KeyError:
                raise BundleError(f"bundle has no {name}") from None
            if info.file_size > MAX_MEMBER_BYTES:
                raise BundleError(f"{name} is larger than {MAX_MEMBER_BYTES} bytes")
            out.append(zf.read(info))
        return out


def read_bundle(source: str | Path | bytes | BinaryIO) -> tuple[Detector, dict[str, Any]]:
    """The :class:`Detector` of a bundle (zip path, folder, bytes or file) and its manifest."""
    try:
        raw_manifest, raw_params = _read_members(source, ("manifest.json", "model.npz"))
        manifest = json.loads(raw_manifest)
    except (zipfile.BadZipFile, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise BundleError(f"not a bundle: {exc}") from None
    params = load_npz(raw_params)
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise BundleError(f"manifest format is not {FORMAT}")
    try:
        detector = detector_from_manifest(manifest, params)
    except (KeyError, TypeError, ValueError) as exc:
        raise BundleError(f"manifest is incomplete or invalid: {exc}") from None
    return detector, manifest


def load(source: str | Path | bytes | BinaryIO) -> Detector:
    """The detector of a bundle: the zip (path, bytes or file) or the unzipped folder."""
    return read_bundle(source)[0]


def read_test_vectors(source: str | Path | bytes | BinaryIO) -> dict[str, np.ndarray]:
    """The bundle's test vectors: preprocessed ``windows`` and their expected ``scores``."""
    (payload,) = _read_members(source, ("test_vectors.npz",))
    return load_npz(payload)


def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    """The columns of a CSV file whose first row names them: {name: float samples}."""
    with open(path, newline="", encoding="utf-8-sig") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise ValueError(f"{path}: empty CSV (expected a header row of channel names)")
    header, body = [h.strip() for h in rows[0]], [r for r in rows[1:] if r]
    try:
        values = np.array([[float(v) for v in r] for r in body], dtype=np.float64)
    except ValueError as exc:
        raise ValueError(f"{path}: not a numeric CSV: {exc}") from None
    values = values.reshape(len(body), len(header))
    return {name: values[:, k] for k, name in enumerate(header)}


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
    """Nanoseconds of ``n`` :meth:`Detector.push` calls, each scoring a window.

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
    detector.columns(samples)  # the shape is checked; the rows are pushed as given
    samples = np.asarray(samples, dtype=np.float64)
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
