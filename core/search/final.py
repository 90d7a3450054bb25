"""Selection of the detector (SPEC §3 step 5) and the final unit that trains and evaluates it.

The final unit retrains the selected configuration on the training recordings with the
seed of one of the repetitions that scored it — the one whose validation cost is the
median of the configuration's seeds — so the detector that ships is one whose validation
figures were measured during the search, reproduced identically; it wraps it in the
runtime detector and evaluates it: window metrics, stream replay and the threshold
baseline on validation, and window metrics and stream replay on the test groups (their
only use). Its record carries the detector's parameters, so the bundle can be built from
the record alone.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..bundle import detector_from_manifest, detector_manifest
from ..config import DetectorConfig
from ..fitting import FitResult
from ..preparation import PreparedData
from ..runtime import Detector
from .grids import best
from .spec import JobSpec
from .units import evaluation_seeds, evaluation_task, median_seed

# "the smaller model" (SPEC §3 step 5) between kinds, after fewer channels and samples
KIND_SIZE = {"ls": 0, "primal_svm": 1, "boost": 2, "dual_svm": 3, "rnn": 4}


def select(candidates: list[dict[str, Any]]) -> dict[str, Any]:
    """Lowest mean validation cost; ties to the smaller npost, then the smaller model
    (fewer channels, smaller npre, simpler kind, smaller P, wider kernel)."""
    return best(
        candidates,
        lambda c: c["cost"],
        tie=lambda c: (
            c["npost"],
            len(c["channels"]),
            c["npre"],
            KIND_SIZE[c["kind"]],
            c["params"].get("P", 0.0),
            -c["params"].get("length_scale", 0.0),
            c["initial"] or "",
            c["channels"],
        ),
    )


def final_unit_task(spec: JobSpec, candidate: dict[str, Any],
                    channel_names: tuple[str, ...]) -> dict:
    """The final unit's task: the selected configuration by channel names, and the seed
    of its median-cost repetition (``seed_index`` among the job's seeds, its ``seed`` and
    the validation ``seed_cost`` it scored)."""
    task = evaluation_task(candidate["kind"], candidate["channels"], candidate["npre"],
                           candidate["npost"], candidate["params"])
    index = median_seed(candidate["costs"])
    return {
        "kind": candidate["kind"],
        "initial": candidate["initial"],
        "channels": [channel_names[i] for i in candidate["channels"]],
        "npre": candidate["npre"],
        "npost": candidate["npost"],
        "params": candidate["params"],
        "seed_index": index,
        "seed": evaluation_seeds(spec, task)[index],
        "seed_cost": candidate["costs"][index],
    }


def final_record(result: FitResult, initial: str | None, extra: dict | None = None) -> dict:
    """The final unit's record: the ``selected`` result and the detector's parameters."""
    det = result.detector
    return {
        "selected": result.selected(initial),
        "detector": {
            **detector_manifest(det),
            "params": {k: {"dtype": str(v.dtype), "shape": list(v.shape),
                           "values": np.asarray(v).ravel().tolist()}
                       for k, v in sorted(det.params.items())},
        },
        "test_windows": result.test_windows().tolist(),
        "mining": {"trainings": result.trace.trainings, "windows": result.trace.n_selected},
        **(extra or {}),
    }


def detector_from_record(record: dict[str, Any]) -> Detector:
    """Rebuild the runtime detector from a final record (exact: JSON floats round-trip)."""
    d = record["detector"]
    params = {k: np.asarray(p["values"], dtype=p["dtype"]).reshape(p["shape"])
              for k, p in d["params"].items()}
    return detector_from_manifest(d, params)


def config_of(task: dict[str, Any]) -> DetectorConfig:
    return DetectorConfig(task["kind"], tuple(task["channels"]), task["npre"], task["npost"],
                          dict(task["params"]))


def run_final(data: PreparedData, task: dict[str, Any]) -> dict[str, Any]:
    """Retrain the selected staged-search configuration with mining, with the seed of its
    median repetition, and evaluate it."""
    from ..fitting import fit_prepared

    result = fit_prepared(data, config_of(task), seed=data.seed, training_seed=task["seed"])
    return final_record(result, task["initial"])
