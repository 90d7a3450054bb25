"""The bundle zip of SPEC §4: manifest.json, model.npz, model.onnx, test_vectors.npz, README.txt.

``model.onnx`` (:mod:`core.onnx_export`) scores preprocessed windows as the numpy runtime
does, for controllers that run ONNX rather than Python; :func:`read_bundle` ignores it.
Writing is deterministic (fixed member order and timestamps, arrays serialised without
pickles, a deterministic ONNX model), so the same detector and manifest give byte-identical
bundles. Reading uses numpy alone with ``allow_pickle=False``.
"""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from .preprocessing import Preprocessing
from .runtime import Detector

FORMAT = "transient-bundle/1"
_EPOCH = (1980, 1, 1, 0, 0, 0)
MAX_MEMBER_BYTES = 256 * 1024 * 1024


class BundleError(ValueError):
    """A file that is not a valid Transient bundle; the message says what is wrong."""


def _zip_member(zf: zipfile.ZipFile, name: str, payload: bytes) -> None:
    info = zipfile.ZipInfo(name, date_time=_EPOCH)
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = 0o644 << 16
    zf.writestr(info, payload)


def npz_bytes(arrays: Mapping[str, np.ndarray]) -> bytes:
    """An ``.npz`` archive of ``arrays`` with fixed timestamps (np.savez stamps the clock)."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as zf:
        for name in sorted(arrays):
            array = np.asarray(arrays[name])
            if array.dtype == object:
                raise ValueError(f"array {name!r} has dtype object; bundles hold no pickles")
            member = io.BytesIO()
            np.lib.format.write_array(member, array.copy(order="C"), allow_pickle=False)
            _zip_member(zf, f"{name}.npy", member.getvalue())
    return buffer.getvalue()


def load_npz(payload: bytes) -> dict[str, np.ndarray]:
    """Arrays of an ``.npz`` payload, refusing pickled objects."""
    try:
        with np.load(io.BytesIO(payload), allow_pickle=False) as npz:
            return {name: npz[name] for name in npz.files}
    except (ValueError, OSError, zipfile.BadZipFile) as exc:
        raise BundleError(f"unreadable array archive: {exc}") from None


def detector_manifest(detector: Detector) -> dict[str, Any]:
    """The runtime part of the manifest: what :func:`read_bundle` needs to rebuild it."""
    return {
        "kind": detector.kind,
        "channels": list(detector.channels),
        "channel_indices": list(detector.channel_indices),
        "dataset_channels": list(detector.dataset_channels),
        "sample_rate_hz": detector.sample_rate_hz,
        "npre": detector.npre,
        "npost": detector.npost,
        "window_length": detector.window_length,
        "preprocessing": detector.preprocessing.to_dict(),
        "decision_threshold": detector.threshold,
    }


def detector_from_manifest(manifest: Mapping[str, Any], params: Mapping) -> Detector:
    """The inverse of :func:`detector_manifest`, given the classifier's parameters."""
    return Detector(
        kind=manifest["kind"],
        params=params,
        dataset_channels=manifest["dataset_channels"],
        channel_indices=manifest["channel_indices"],
        npre=manifest["npre"],
        npost=manifest["npost"],
        preprocessing=Preprocessing.from_dict(manifest["preprocessing"]),
        sample_rate_hz=manifest["sample_rate_hz"],
        threshold=manifest["decision_threshold"],
    )


_README = """Transient detector bundle ({format})

kind: {kind}; channels: {channels}; npre={npre}, npost={npost} at {rate} Hz.

Run it with numpy alone:

    from core.runtime import Detector
    from core.bundle import read_bundle
    detector, manifest = read_bundle("model.zip")
    scores = detector.scan(recording)          # T x {n_columns} array, columns {columns}
    fired = detector.detect(recording)          # sample indices where it fires
    for sample in stream:                       # or one sample at a time
        score = detector.push(sample)           # None until a full window is seen
        if score is not None and score > detector.threshold: ...

A score at sample s belongs to the window anchored at s - npost. Preprocessing
(offset removal "{offset}", per-channel scale) is applied inside the detector on raw
samples. test_vectors.npz holds preprocessed windows and their expected scores.

Or run model.onnx, e.g. with onnxruntime. Its input "windows" is float32
[batch, window, channels]: {length} samples (npre+1+npost) of the channels {channels},
in that order, after the preprocessing of manifest.json (offset removal, per-channel scale);
its output "scores" [batch] are the detector's scores (> decision_threshold: transient):

    import numpy as np, onnxruntime
    session = onnxruntime.InferenceSession("model.onnx")
    X, anchors = detector.windows(recording)    # preprocessed, channel by channel
    windows = X.reshape(len(X), {n_channels}, {length}).transpose(0, 2, 1).astype(np.float32)
    scores = session.run(["scores"], {{"windows": windows}})[0]   # score of sample anchors + npost
"""


def onnx_entry(detector: Detector) -> dict[str, Any]:
    # onnx is needed to write a bundle, never to read one (numpy alone runs it)
    from .onnx_export import onnx_manifest_entry

    return onnx_manifest_entry(detector)


def onnx_model(detector: Detector) -> bytes:
    from .onnx_export import detector_to_onnx

    return detector_to_onnx(detector)


def write_bundle(
    detector: Detector,
    target: str | Path | BinaryIO,
    *,
    manifest: Mapping[str, Any] | None = None,
    test_windows: np.ndarray | None = None,
) -> bytes:
    """Write the bundle to ``target`` and return its bytes.

    ``manifest`` adds fields (model name and version, validation metrics, provenance,
    created_at) to the runtime fields; ``test_windows`` are preprocessed windows whose
    expected scores are stored beside them.
    """
    full = {
        "format": FORMAT,
        **(manifest or {}),
        **detector_manifest(detector),
        "onnx": onnx_entry(detector),
    }
    if test_windows is None:
        test_windows = np.empty((0, detector.window_length * len(detector.channels)))
    test_windows = np.asarray(test_windows, dtype=np.float64)
    vectors = {"windows": test_windows, "scores": detector.score_windows(test_windows)}
    readme = _README.format(
        format=FORMAT,
        kind=detector.kind,
        channels=", ".join(detector.channels),
        npre=detector.npre,
        npost=detector.npost,
        rate=detector.sample_rate_hz,
        n_columns=len(detector.dataset_channels),
        columns=", ".join(detector.dataset_channels),
        offset=detector.preprocessing.offset,
        length=detector.window_length,
        n_channels=len(detector.channels),
    )
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as zf:
        _zip_member(zf, "manifest.json", json.dumps(full, indent=1, sort_keys=True).encode())
        _zip_member(zf, "model.npz", npz_bytes(detector.params))
        _zip_member(zf, "model.onnx", onnx_model(detector))
        _zip_member(zf, "test_vectors.npz", npz_bytes(vectors))
        _zip_member(zf, "README.txt", readme.encode())
    payload = buffer.getvalue()
    if isinstance(target, str | Path):
        Path(target).write_bytes(payload)
    else:
        target.write(payload)
    return payload


def _read_member(zf: zipfile.ZipFile, name: str) -> bytes:
    try:
        info = zf.getinfo(name)
    except KeyError:
        raise BundleError(f"bundle has no {name}") from None
    if info.file_size > MAX_MEMBER_BYTES:
        raise BundleError(f"{name} is larger than {MAX_MEMBER_BYTES} bytes")
    return zf.read(info)


def read_bundle(source: str | Path | bytes | BinaryIO) -> tuple[Detector, dict[str, Any]]:
    """The :class:`Detector` of a bundle and its manifest (numpy only, no pickles)."""
    if isinstance(source, bytes):
        source = io.BytesIO(source)
    try:
        with zipfile.ZipFile(source) as zf:
            manifest = json.loads(_read_member(zf, "manifest.json"))
            params = load_npz(_read_member(zf, "model.npz"))
    except (zipfile.BadZipFile, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise BundleError(f"not a bundle: {exc}") from None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise BundleError(f"manifest format is not {FORMAT}")
    try:
        detector = detector_from_manifest(manifest, params)
    except (KeyError, TypeError, ValueError) as exc:
        raise BundleError(f"manifest is incomplete or invalid: {exc}") from None
    return detector, manifest


def read_test_vectors(source: str | Path | bytes) -> dict[str, np.ndarray]:
    """The bundle's test vectors: preprocessed ``windows`` and their expected ``scores``."""
    if isinstance(source, bytes):
        source = io.BytesIO(source)
    with zipfile.ZipFile(source) as zf:
        return load_npz(_read_member(zf, "test_vectors.npz"))


__all__ = ["FORMAT", "BundleError", "read_bundle", "read_test_vectors", "write_bundle"]
