"""Units of work: small, independent, JSON-able tasks, and the one that most stages run.

A unit is identified by its stage and a key derived from its content; its seeds come from
the job seed and that key (never from execution order), so running it twice — on any
worker, in any order — gives the same record.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..classifiers import make_classifier
from ..preparation import PreparedData
from ..seeding import derive_seeds
from ..training import seed_costs
from .spec import JobSpec


@dataclass(frozen=True)
class Unit:
    """One task of a stage: ``task`` is a JSON-able dict the stage's runner understands."""

    stage: str
    key: str
    task: dict[str, Any]

    @property
    def id(self) -> str:
        return f"{self.stage}:{self.key}"

    def to_dict(self) -> dict[str, Any]:
        return {"stage": self.stage, "key": self.key, "task": self.task}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Unit:
        return cls(d["stage"], d["key"], d["task"])


@dataclass(frozen=True)
class Stage:
    """The units of one stage; the stage is done when every unit has a record."""

    name: str
    units: tuple[Unit, ...]


def evaluation_task(
    kind: str, channels: tuple[int, ...], npre: int, npost: int, params: dict | None = None
) -> dict[str, Any]:
    """The task of evaluating one classifier configuration over the job's seeds."""
    return {
        "kind": kind,
        "channels": [int(c) for c in channels],
        "npre": int(npre),
        "npost": int(npost),
        "params": dict(sorted((params or {}).items())),
    }


def evaluation_key(task: dict[str, Any]) -> str:
    """A readable, content-derived key: identical evaluations share it across stages."""
    params = ",".join(f"{k}={v!r}" for k, v in task["params"].items())
    channels = ".".join(str(c) for c in task["channels"])
    return f"{task['kind']}|ch{channels}|pre{task['npre']}|post{task['npost']}|{params}"


def evaluation_unit(stage: str, task: dict[str, Any]) -> Unit:
    return Unit(stage, evaluation_key(task), task)


def unique_units(units: list[Unit]) -> tuple[Unit, ...]:
    """Units with duplicate keys removed, sorted by key (a deterministic order)."""
    return tuple(sorted({u.key: u for u in units}.values(), key=lambda u: u.key))


def evaluation_seeds(spec: JobSpec, task: dict[str, Any]) -> list[int]:
    """The seeds of one configuration's repetitions (S III-C), from the job seed and the
    task's content: the final unit retrains with one of them."""
    return derive_seeds(spec.seed, spec.settings.seeds, json.dumps(task, sort_keys=True))


def median_seed(costs: list[float]) -> int:
    """The index of the seed whose cost is the median of ``costs`` (the lower median for
    an even count; equal costs in seed order): a representative repetition, neither the
    luckiest nor the unluckiest."""
    order = sorted(range(len(costs)), key=lambda k: (costs[k], k))
    return order[(len(costs) - 1) // 2]


def run_evaluation(spec: JobSpec, data: PreparedData, task: dict[str, Any]) -> dict[str, Any]:
    """Validation cost J (S eq. 1) of one configuration for each of the job's seeds, each
    trained with hard-negative mining (S III-C); the configuration's score is their mean."""
    settings = data.settings
    channels = tuple(task["channels"])
    train, validation = data.windows(channels, task["npre"], task["npost"])
    estimator = make_classifier(
        task["kind"], cost_fp=settings.cost_fp, cost_fn=settings.cost_fn, **task["params"]
    )
    seeds = evaluation_seeds(spec, task)
    costs = seed_costs(
        estimator,
        train,
        validation,
        seeds,
        cost_fp=settings.cost_fp,
        cost_fn=settings.cost_fn,
        background_per_recording=settings.background_per_recording,
        mining_iterations=settings.mining_iterations,
        decision_threshold=settings.decision_threshold,
    )
    return {"costs": costs, "cost": float(np.mean(costs))}
