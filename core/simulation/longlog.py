"""``long_log=True``: several guarded-motion cycles chained into one continuous recording.

After each cycle the robot retracts (the contact force and the travel fade out over
``RETRACT`` s), waits ``IDLE`` s, and starts the next
cycle; one sensor records the whole log, so offsets and drift carry across the cycles.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .common import DT_FINE, FS, OVERSAMPLE, Contact, smoothstep, uniform

LOG_SECONDS = 10.0  # s, a log holds as many whole cycles as fit in this
RETRACT = (0.04, 0.08)  # s, the force fades out as the tool lifts off
IDLE = (0.02, 0.1)  # s, until the next cycle starts


def _fade(x: np.ndarray, extra: int, retract: float) -> np.ndarray:
    """``x`` followed by ``extra`` fine points that fade its last value to zero."""
    tau = np.arange(1, extra + 1) * DT_FINE
    tail = x[-1] * (1 - smoothstep(tau, 0.0, retract)).reshape((-1,) + (1,) * (x.ndim - 1))
    return np.concatenate([x, tail])


def _hold(x: np.ndarray, extra: int) -> np.ndarray:
    """``x`` followed by ``extra`` copies of its last value."""
    return np.concatenate([x, np.repeat(x[-1:], extra, axis=0)])


def with_retract(contact: Contact, rng: np.random.Generator) -> tuple[Contact, int]:
    """The cycle followed by its retract and idle time; returns the cycle and the number of
    samples it advances the log by (its fine arrays hold exactly that many × OVERSAMPLE)."""
    retract = uniform(rng, *RETRACT)
    k = int(np.ceil((retract + uniform(rng, *IDLE)) * FS))
    extra = k * OVERSAMPLE - 1
    travel = _fade(contact.travel, extra, retract)
    moving = np.linalg.norm(contact.velocity, axis=1) > 0
    heading = contact.velocity[np.flatnonzero(moving)[-1]] if moving.any() else np.zeros(3)
    heading = heading / max(np.linalg.norm(heading), 1e-12)
    back = np.gradient(travel[-extra - 1 :], DT_FINE)[1:, None] * heading
    cycle = Contact(
        force=_fade(contact.force, extra, retract),
        moment=_fade(contact.moment, extra, retract),
        point=_hold(contact.point, extra),
        lever_tool=_hold(contact.lever_tool, extra),
        velocity=np.concatenate([contact.velocity, back]),
        travel=travel,
        event_time=contact.event_time,
        n_samples=contact.n_samples - 1 + k,
    )
    return cycle, contact.n_samples - 1 + k


def chain(cycles: list[Contact]) -> Contact:
    """One contact holding ``cycles`` (each from :func:`with_retract`) back to back."""
    parts = {f: np.concatenate([getattr(c, f) for c in cycles] + [getattr(cycles[-1], f)[-1:]])
             for f in ("force", "moment", "point", "lever_tool", "velocity", "travel")}
    n = sum(c.n_samples for c in cycles) + 1
    return replace(cycles[0], n_samples=n, **parts)
