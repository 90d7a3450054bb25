"""The bundle zip of SPEC §4: manifest.json, model.npz, model.onnx, model.c + model.h
(:mod:`core.c_export`), test_vectors.npz, transient_runtime.py (the source of
:mod:`core.runtime`, byte for byte), README.txt.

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

from . import runtime
from .runtime import (
    FORMAT,
    MAX_MEMBER_BYTES,
    BundleError,
    Detector,
    detector_from_manifest,
    load_npz,
    read_bundle,
    read_test_vectors,
)

_EPOCH = (1980, 1, 1, 0, 0, 0)
RUNTIME_FILE = "transient_runtime.py"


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
        "trigger": trigger_manifest(detector),
    }


def trigger_manifest(detector: Detector) -> dict[str, Any]:
    """How scores become detections, in push, detect and the stream replay alike."""
    return {
        "threshold": detector.threshold,
        "mode": detector.mode,
        "refractory": detector.refractory,
        "arming_s": detector.arming_s,
        "arming_samples": detector.arming,
        "rule": ("sample n (0 = the stream's first) triggers when its score > threshold, "
                 "n >= arming_samples, n >= the previous detection + refractory, and, in "
                 "mode 'first', there was no detection since the last reset()"),
    }


def runtime_source() -> bytes:
    """The bytes of ``transient_runtime.py``: the source of :mod:`core.runtime` itself."""
    return Path(runtime.__file__).read_bytes()


_README = """Transient detector bundle ({format}){model}

kind: {kind}; reads the channels {channels} (in that order) at {rate} Hz; windows of
npre={npre} + 1 + npost={npost} = {length} samples; a score at sample s belongs to the window
anchored at s - npost. Trigger: score > {threshold}, mode "{mode}", refractory period
{refractory} samples, arming {arming_s} s ({arming} samples): what the job's stream replay
counted, what `transient detect` reports and what push() returns.

Files: manifest.json (all of this, machine-readable: "trigger", "preprocessing", ...),
model.npz (parameters), transient_runtime.py (the runtime; numpy and the standard library
only), model.onnx, model.c + model.h (C99, libm only), test_vectors.npz (preprocessed
windows and their expected scores).

Python with numpy alone: in the folder this bundle was unzipped into, with a CSV file
recording.csv whose header row names the channels ({channels}; other columns are
ignored), this runs as written:

    import transient_runtime as tr

    detector = tr.load(".")                     # this folder, or the .zip file itself
    recording = tr.read_csv("recording.csv")    # {{channel name: samples}}
    scores = detector.scan(recording)           # one score per sample, NaN before a window
    print("detections:", detector.detect(recording).tolist())  # as `transient detect`
    detector.reset()                            # a new stream (also unlatches mode "first")
    for n, sample in enumerate(zip(*(recording[c] for c in detector.channels))):
        if detector.push(sample):               # True once per detection
            print("trigger at sample", n)

push() takes one sample: the values of {channels} in that order, or a dict by channel
name (extra names are ignored); so do scan() and detect() for whole recordings (a dict
of columns, or a T x {n_channels} array). Offset removal ("{offset}") and the per-channel
scale are applied inside the detector on raw samples.

In C (C99, no allocation, libm only; build with cc -std=c99 -O2 your.c model.c -lm):

    #include "model.h"
    static transient_detector det;       /* all buffers inside, sizes fixed at compile time */
    transient_init(&det);
    /* per sample: double sample[TRANSIENT_CHANNELS] = {{{c_sample}}}; */
    if (transient_push(&det, sample)) stop_motion();   /* 1 once per detection, as push() */
    transient_reset(&det);               /* a new motion: unlatches mode "first" */

Or run model.onnx, e.g. with onnxruntime. Its input "windows" is float32
[batch, window, channels]: {length} samples (npre+1+npost) of the channels {channels},
in that order, after the preprocessing of manifest.json (offset removal, per-channel scale);
its output "scores" [batch] are the detector's scores (> the threshold: transient):

    import numpy as np, onnxruntime
    session = onnxruntime.InferenceSession("model.onnx")
    X, anchors = detector.windows(recording)    # preprocessed, channel by channel
    windows = X.reshape(len(X), {n_channels}, {length}).transpose(0, 2, 1).astype(np.float32)
    scores = session.run(["scores"], {{"windows": windows}})[0]   # score of sample anchors + npost
"""


def readme_text(detector: Detector, manifest: Mapping[str, Any]) -> str:
    """README.txt: what the bundle holds and a snippet that runs as written."""
    model = manifest.get("model") or {}
    named = f": model {model['name']} version {model['version']}" if model.get("name") else ""
    return _README.format(
        format=FORMAT, model=named, kind=detector.kind, channels=", ".join(detector.channels),
        npre=detector.npre, npost=detector.npost, rate=detector.sample_rate_hz,
        length=detector.window_length, threshold=detector.threshold, mode=detector.mode,
        refractory=detector.refractory, arming_s=detector.arming_s, arming=detector.arming,
        n_channels=len(detector.channels), offset=detector.preprocessing.offset,
        c_sample=", ".join(detector.channels),
    )


def onnx_entry(detector: Detector) -> dict[str, Any]:
    # onnx is needed to write a bundle, never to read one (numpy alone runs it)
    from .onnx_export import onnx_manifest_entry

    return onnx_manifest_entry(detector)


def c_files(detector: Detector) -> tuple[bytes, bytes]:
    """``model.c`` and ``model.h``: the detector in dependency-free C99."""
    from .c_export import c_header, c_source

    return c_source(detector).encode(), c_header(detector).encode()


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
    readme = readme_text(detector, full)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as zf:
        _zip_member(zf, "manifest.json", json.dumps(full, indent=1, sort_keys=True).encode())
        _zip_member(zf, "model.npz", npz_bytes(detector.params))
        _zip_member(zf, "model.onnx", onnx_model(detector))
        source, header = c_files(detector)
        _zip_member(zf, "model.c", source)
        _zip_member(zf, "model.h", header)
        _zip_member(zf, "test_vectors.npz", npz_bytes(vectors))
        _zip_member(zf, RUNTIME_FILE, runtime_source())
        _zip_member(zf, "README.txt", readme.encode())
    payload = buffer.getvalue()
    if isinstance(target, str | Path):
        Path(target).write_bytes(payload)
    else:
        target.write(payload)
    return payload


__all__ = ["FORMAT", "MAX_MEMBER_BYTES", "RUNTIME_FILE", "BundleError", "detector_from_manifest",
           "detector_manifest", "load_npz", "read_bundle", "read_test_vectors", "runtime_source",
           "write_bundle"]
