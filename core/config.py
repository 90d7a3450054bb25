"""Settings of training and evaluation (SPEC §3), with the papers' defaults, JSON-able."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

from .recordings import Dataset, Recording

REPLAY_MODES = ("first", "continuous")

# What each annotation admits (bool is not a number here, though Python says it is).
_TYPES: dict[str, tuple[type, ...]] = {
    "int": (int,), "float": (int, float), "str": (str,), "int | None": (int, type(None)),
    "tuple[float, ...]": (tuple,), "float | None": (int, float, type(None)),
}


def check_types(instance: Any) -> None:
    """TypeError-free validation of a settings dataclass: ValueError naming the field
    whose value is not of its annotated type (e.g. ``seeds`` = 1.5)."""
    for f in fields(instance):
        value = getattr(instance, f.name)
        admitted = _TYPES.get(str(f.type))
        if admitted is None:
            continue
        ok = isinstance(value, admitted) and not isinstance(value, bool)
        if ok and f.type == "tuple[float, ...]":
            ok = all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        if not ok:
            kind = {"int": "an integer", "float": "a number", "str": "a string",
                    "int | None": "an integer or null", "float | None": "a number or null",
                    "tuple[float, ...]": "a list of numbers"}[str(f.type)]
            raise ValueError(f"{f.name} must be {kind}, got {value!r}")


#: upper bounds of the settings a job may ask for: each multiplies a unit's work, and a
#: shared service must refuse e.g. ``seeds: 1e9`` at once instead of running it for years
MAX_SEEDS = 100
MAX_MINING_ITERATIONS = 100
MAX_BACKGROUND_PER_RECORDING = 10_000
MAX_SAMPLES_SETTING = 1_000_000  # label_tolerance, baseline_samples, max_delay, refractory
MAX_COST = 1e6
MAX_HORIZON_S = 3600.0


def finite(*values: float) -> bool:
    """True when every value is a finite number (NaN and ±inf are not)."""
    return all(math.isfinite(v) for v in values)


MAX_ARMING_S = 60.0


@dataclass(frozen=True)
class Settings:
    """Every knob of training and evaluation; defaults as in SPEC §3 and S.

    ``offset`` and ``replay`` may be ``"auto"``: :meth:`resolve` turns them into
    ``baseline``/``first`` when every recording that holds the label holds exactly one
    event of it (one guarded motion each) and into ``window``/``continuous`` otherwise
    (long logs). ``test_fraction`` of the groups (at least one, when there are ≥ 4) is held
    out as the test set, ``validation_fraction`` of the others validates.
    ``max_delay`` (samples) widens a stream-replay hit interval after the event;
    ``refractory`` (samples, continuous replay) defaults to the window length;
    ``arming_s`` (seconds, 0 to 60): no detection counts before that time from the start of
    a recording (or a :meth:`~core.runtime.Detector.reset`), in the replay and the runtime;
    ``threshold_horizon_s`` bounds how late the threshold baseline may fire after an event.
    ``max_false_alarms_per_hour`` (the operating point; ≥ 0, default None: keep
    ``decision_threshold``): the shipped threshold is the one of the validation threshold
    curve that keeps false alarms per hour of replayed validation signal within the budget
    with the most hits, then the least median delay, then the lowest threshold.
    """

    cost_fp: float = 1.0
    cost_fn: float = 1.0
    label_tolerance: int = 2
    background_per_recording: int = 20
    mining_iterations: int = 10
    seeds: int = 10
    validation_fraction: float = 0.5
    test_fraction: float = 0.25
    offset: str = "auto"
    baseline_samples: int = 25
    replay: str = "auto"
    max_delay: int = 25
    refractory: int | None = None
    arming_s: float = 0.0
    threshold_horizon_s: float = 1.0
    decision_threshold: float = 0.0
    max_false_alarms_per_hour: float | None = None

    def __post_init__(self) -> None:
        check_types(self)
        checks = [
            (finite(self.cost_fp, self.cost_fn) and 0 < self.cost_fp <= MAX_COST
             and 0 < self.cost_fn <= MAX_COST, f"cost_fp and cost_fn must be in (0, {MAX_COST:g}]"),
            (0 <= self.label_tolerance <= MAX_SAMPLES_SETTING,
             f"label_tolerance must be in 0..{MAX_SAMPLES_SETTING}"),
            (1 <= self.background_per_recording <= MAX_BACKGROUND_PER_RECORDING,
             f"background_per_recording must be in 1..{MAX_BACKGROUND_PER_RECORDING}"),
            (1 <= self.mining_iterations <= MAX_MINING_ITERATIONS,
             f"mining_iterations must be in 1..{MAX_MINING_ITERATIONS}"),
            (1 <= self.seeds <= MAX_SEEDS, f"seeds must be in 1..{MAX_SEEDS}"),
            (0 < self.validation_fraction < 1, "validation_fraction must be in (0, 1)"),
            (0 <= self.test_fraction < 1, "test_fraction must be in [0, 1)"),
            (self.offset in ("auto", "baseline", "window"), "offset must be auto|baseline|window"),
            (1 <= self.baseline_samples <= MAX_SAMPLES_SETTING,
             f"baseline_samples must be in 1..{MAX_SAMPLES_SETTING}"),
            (self.replay in ("auto", *REPLAY_MODES), "replay must be auto|first|continuous"),
            (0 <= self.max_delay <= MAX_SAMPLES_SETTING,
             f"max_delay must be in 0..{MAX_SAMPLES_SETTING}"),
            (self.refractory is None or 1 <= self.refractory <= MAX_SAMPLES_SETTING,
             f"refractory must be in 1..{MAX_SAMPLES_SETTING}"),
            (finite(self.threshold_horizon_s) and 0 < self.threshold_horizon_s <= MAX_HORIZON_S,
             f"threshold_horizon_s must be in (0, {MAX_HORIZON_S:g}]"),
            (finite(self.decision_threshold), "decision_threshold must be a finite number"),
            (self.max_false_alarms_per_hour is None
             or (finite(self.max_false_alarms_per_hour) and self.max_false_alarms_per_hour >= 0),
             "max_false_alarms_per_hour must be a finite number ≥ 0 (or null)"),
            (finite(self.arming_s) and 0 <= self.arming_s <= MAX_ARMING_S,
             f"arming_s must be in [0, {MAX_ARMING_S:g}]"),
        ]
        for ok, message in checks:
            if not ok:
                raise ValueError(message)

    def resolve(self, recordings: Dataset | Iterable[Recording], label: str) -> Settings:
        """Settings with ``auto`` modes decided from the recordings (SPEC §3 defaults).

        Only the recordings that hold the label decide: one without any event of it (a
        stretch of background, which S recommends adding) does not turn a set of guarded
        motions into a "long log".
        """
        counts = [len(r.event_indices(label)) for r in recordings]
        single = all(c == 1 for c in counts if c > 0)
        return replace(
            self,
            offset=("baseline" if single else "window") if self.offset == "auto" else self.offset,
            replay=("first" if single else "continuous") if self.replay == "auto" else self.replay,
        )

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Settings:
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown settings: {', '.join(sorted(unknown))}")
        return cls(**d)


@dataclass(frozen=True)
class DetectorConfig:
    """One detector configuration: classifier kind and parameters, channels, npre, npost."""

    kind: str
    channels: tuple[str, ...]
    npre: int
    npost: int
    params: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.npre < 0 or self.npost < 0:
            raise ValueError("npre and npost must be ≥ 0")
        if not self.channels:
            raise ValueError("a detector needs at least one channel")
        if len(set(self.channels)) != len(self.channels):
            raise ValueError("channels must be distinct")
        object.__setattr__(self, "channels", tuple(self.channels))

    def channel_indices(self, dataset_channels: tuple[str, ...]) -> tuple[int, ...]:
        missing = [c for c in self.channels if c not in dataset_channels]
        if missing:
            raise ValueError(
                f"unknown channels {missing}; the dataset has {list(dataset_channels)}"
            )
        return tuple(dataset_channels.index(c) for c in self.channels)

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "channels": list(self.channels),
            "npre": self.npre,
            "npost": self.npost,
            "params": dict(self.params),
        }
