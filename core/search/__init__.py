"""The systematic searches of both papers as a plan of units and reducers (pure library).

- :mod:`.spec` — the job spec and the profiles ``paper``, ``standard``, ``quick``;
- :mod:`.units` — units of work and the evaluation most stages run;
- :mod:`.staged` — S III-F: channels, npost, npre, SVM grids;
- :mod:`.rnn` — K II-C: grow npre = npost, lower npost, final training;
- :mod:`.final` — selection (SPEC §3 step 5) and the final unit;
- :mod:`.plan` — stages in order, the executor protocol, the job result;
- :mod:`.count` — the most units a job can build, counted from its spec.
"""

from .count import max_units
from .final import detector_from_record
from .plan import assemble, first_stage, next_stage, run_plan, run_unit, stage_names
from .spec import PROFILES, JobSpec, StageSettings
from .units import Stage, Unit

__all__ = [
    "PROFILES",
    "JobSpec",
    "Stage",
    "StageSettings",
    "Unit",
    "assemble",
    "detector_from_record",
    "first_stage",
    "max_units",
    "next_stage",
    "run_plan",
    "run_unit",
    "stage_names",
]
