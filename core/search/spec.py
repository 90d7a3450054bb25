"""The job spec of a search and the profiles ``paper``, ``standard`` and ``quick``.

A spec is what a user submits (event, procedure, profile, seed, settings overrides); the
profile fills in the stage settings. Every field is JSON-able, so a spec travels to any
executor and is stored with the job.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

from ..config import Settings, check_types, finite

PROCEDURES = ("staged", "rnn")
#: upper bounds of the stage settings (each multiplies the units of a job or their work)
MAX_GRID_POINTS = 50  # values in each of primal_P, dual_P, dual_l
MAX_REFINE_POINTS = 25
MAX_DUAL_REFINE_POINTS = 10
MAX_RNN_RATIO = 1000
MAX_GRID_VALUE = 1e12
MAX_PENALTY = 1e6


@dataclass(frozen=True)
class StageSettings:
    """Settings of the search stages (S III-F, K II-C); profiles set them (see PROFILES).

    ``sweep_step`` thins the npost and npre sweeps 0..n_max; ``primal_P`` and ``dual_P``
    are the coarse logarithmic grids of P, ``dual_l`` the coarse grid of the kernel width
    as multiples of the window dimension D (‖x − z‖² ≈ 2D for prescaled windows);
    ``refine_points`` is the refined grid's size per axis around the best coarse point.
    """

    n_max: int = 30
    max_channels: int = 4
    p1: float = 0.09
    p2: float = 0.5
    sweep_step: int = 1
    primal_P: tuple[float, ...] = (1e-3, 1e-2, 1e-1, 1.0, 1e1, 1e2, 1e3)
    dual_P: tuple[float, ...] = (1e-1, 1.0, 1e1, 1e2, 1e3)
    dual_l: tuple[float, ...] = (0.1, 1.0, 10.0, 100.0)
    refine_points: int = 5
    dual_refine_points: int = 3
    rnn_ratio: int = 20
    rnn_final_ratio: int = 100

    def __post_init__(self) -> None:
        check_types(self)
        checks = [
            (1 <= self.n_max <= 200, "n_max must be in 1..200"),
            (1 <= self.max_channels <= 16, "max_channels must be in 1..16"),
            (finite(self.p1, self.p2) and 0 <= self.p1 <= MAX_PENALTY
             and 0 <= self.p2 <= MAX_PENALTY, f"p1 and p2 must be in [0, {MAX_PENALTY:g}]"),
            (1 <= self.sweep_step <= 200, "sweep_step must be in 1..200"),
            (all(finite(v) and 0 < v <= MAX_GRID_VALUE
                 for v in (*self.primal_P, *self.dual_P, *self.dual_l)),
             f"grid values must be in (0, {MAX_GRID_VALUE:g}]"),
            (len(self.primal_P) >= 1 and len(self.dual_P) >= 1 and len(self.dual_l) >= 1,
             "grids must not be empty"),
            (max(len(self.primal_P), len(self.dual_P), len(self.dual_l)) <= MAX_GRID_POINTS,
             f"grids hold at most {MAX_GRID_POINTS} values each"),
            (1 <= self.refine_points <= MAX_REFINE_POINTS,
             f"refine_points must be in 1..{MAX_REFINE_POINTS}"),
            (1 <= self.dual_refine_points <= MAX_DUAL_REFINE_POINTS,
             f"dual_refine_points must be in 1..{MAX_DUAL_REFINE_POINTS}"),
            (1 <= self.rnn_ratio <= MAX_RNN_RATIO and 1 <= self.rnn_final_ratio <= MAX_RNN_RATIO,
             f"RNN ratios must be in 1..{MAX_RNN_RATIO}"),
        ]
        for ok, message in checks:
            if not ok:
                raise ValueError(message)
        for name in ("primal_P", "dual_P", "dual_l"):
            object.__setattr__(self, name, tuple(sorted(float(v) for v in getattr(self, name))))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> StageSettings:
        """Stage settings from JSON (lists for the grids); unknown names are an error."""
        return _stage_settings(d)

    @property
    def sweep(self) -> tuple[int, ...]:
        """The npost (and npre) values of the sweeps: 0, step, 2·step, … and n_max."""
        values = list(range(0, self.n_max + 1, self.sweep_step))
        if values[-1] != self.n_max:
            values.append(self.n_max)
        return tuple(values)


# What each profile sets; everything else keeps the papers' defaults above and in Settings.
PROFILES: dict[str, dict[str, dict[str, Any]]] = {
    "paper": {"settings": {"seeds": 10, "label_tolerance": 0}, "stages": {}},
    "standard": {
        "settings": {"seeds": 3, "mining_iterations": 5},
        "stages": {
            "sweep_step": 2,
            "primal_P": (1e-2, 1e-1, 1.0, 1e1, 1e2),
            "dual_P": (1e-1, 1.0, 1e1, 1e2),
            "dual_l": (0.3, 3.0, 30.0),
            "refine_points": 3,
            "dual_refine_points": 3,
            "rnn_ratio": 20,
            "rnn_final_ratio": 50,
        },
    },
    "quick": {
        "settings": {"seeds": 1, "mining_iterations": 3},
        "stages": {
            "n_max": 15,
            "max_channels": 3,
            "sweep_step": 3,
            "primal_P": (1e-2, 1.0, 1e2),
            "dual_P": (1.0, 1e2),
            "dual_l": (1.0, 10.0),
            "refine_points": 3,
            "dual_refine_points": 2,
            "rnn_ratio": 10,
            "rnn_final_ratio": 20,
        },
    },
}


# Per-procedure defaults, applied between the profile's settings and the caller's. The RNN
# procedure removes each window's own offset: joint torques carry configuration-dependent
# gravity and friction offsets that drift during a motion (K II-B uses raw torques and
# short windows), and a start-of-recording baseline lets that drift into every window.
PROCEDURE_SETTINGS: dict[str, dict[str, Any]] = {"staged": {}, "rnn": {"offset": "window"}}


@dataclass(frozen=True)
class JobSpec:
    """What to search: the event, the procedure (``staged`` S III-F, ``rnn`` K II-C), the
    profile, the job seed, and overrides of settings and stage settings."""

    event: str
    procedure: str = "staged"
    profile: str = "standard"
    seed: int = 0
    settings: Settings = field(default_factory=Settings)
    stages: StageSettings = field(default_factory=StageSettings)

    def __post_init__(self) -> None:
        if not self.event:
            raise ValueError("event must name a label")
        if self.procedure not in PROCEDURES:
            raise ValueError(f"procedure must be one of {PROCEDURES}, got {self.procedure!r}")
        if self.profile not in PROFILES:
            raise ValueError(f"profile must be one of {tuple(PROFILES)}, got {self.profile!r}")

    @classmethod
    def create(
        cls,
        event: str,
        *,
        procedure: str = "staged",
        profile: str = "standard",
        seed: int = 0,
        settings: dict[str, Any] | None = None,
        stages: dict[str, Any] | None = None,
    ) -> JobSpec:
        """A spec whose settings are the profile's, then the caller's overrides."""
        if profile not in PROFILES:
            raise ValueError(f"profile must be one of {tuple(PROFILES)}, got {profile!r}")
        chosen = PROFILES[profile]
        return cls(
            event=event,
            procedure=procedure,
            profile=profile,
            seed=int(seed),
            settings=Settings.from_dict({**chosen["settings"],
                                         **PROCEDURE_SETTINGS.get(procedure, {}),
                                         **(settings or {})}),
            stages=_stage_settings({**chosen["stages"], **(stages or {})}),
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "event": self.event,
            "procedure": self.procedure,
            "profile": self.profile,
            "seed": self.seed,
            "settings": self.settings.to_dict(),
            "stage_settings": {k: list(v) if isinstance(v, tuple) else v
                               for k, v in asdict(self.stages).items()},
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> JobSpec:
        return cls(
            event=d["event"],
            procedure=d["procedure"],
            profile=d["profile"],
            seed=int(d["seed"]),
            settings=Settings.from_dict(d["settings"]),
            stages=_stage_settings(d["stage_settings"]),
        )

    def with_settings(self, settings: Settings) -> JobSpec:
        return replace(self, settings=settings)


def _stage_settings(d: dict[str, Any]) -> StageSettings:
    known = {f.name for f in fields(StageSettings)}
    unknown = set(d) - known
    if unknown:
        raise ValueError(f"unknown stage settings: {', '.join(sorted(unknown))}")
    return StageSettings(**{k: tuple(v) if isinstance(v, list | tuple) else v
                            for k, v in d.items()})
