"""``simulate``: datasets of guarded motions with labelled transients (S, K)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..recordings import Dataset, Event, Recording
from . import hard, longlog, slide, snap
from .common import FS, FS_FINE, Contact
from .sensors import (
    FT_CHANNELS,
    FT_DRIFT_HARD,
    FT_NOISE_HARD,
    JOINT_CHANNELS,
    Arm,
    ft_reading,
    hard_arm,
    joint_reading,
)

MOTIONS = ("snap", "slide")
SENSORS = ("ft", "joints", "ft+joints")
DIFFICULTIES = ("default", "hard")
_MOTION_CODE = {"snap": 1, "slide": 2}
_SENSOR_CODE = {"ft": 1, "joints": 2}
_PART, _RECORDING, _HARD_PART, _HARD, _LONG = 0, 1, 2, 3, 4  # stream kinds


def _part_rng(seed: int, motion: str, part: int) -> np.random.Generator:
    """A part's physical parameters: the same switch whichever sensor records it."""
    return np.random.default_rng(np.random.SeedSequence([seed, _MOTION_CODE[motion], _PART, part]))


def _hard_part_rng(seed: int, motion: str, part: int) -> np.random.Generator:
    """A part's widened parameters and its posture for difficulty "hard"."""
    return np.random.default_rng(
        np.random.SeedSequence([seed, _MOTION_CODE[motion], _HARD_PART, part])
    )


def _recording_rngs(seed: int, motion: str, sensor: str, part: int, rec: int, *cycle: int):
    """Independent streams for one recording's (or one cycle's) motion variation, its
    sensor, the joint torques of ``ft+joints``, and the hard-mode variation."""
    kind = _RECORDING if not cycle else _LONG
    ss = np.random.SeedSequence(
        [seed, _MOTION_CODE[motion], kind, _SENSOR_CODE[sensor], part, rec, *cycle]
    )
    return [np.random.default_rng(s) for s in ss.spawn(4)] + [
        np.random.default_rng(np.random.SeedSequence([*ss.entropy, _HARD]))
    ]


def event_index(contact: Contact) -> int:
    """The first output sample at or after the release/drop instant of the model state."""
    released = np.arange(contact.n_samples) * (1.0 / FS) >= contact.event_time
    return int(np.argmax(released))


def event_size(contact: Contact) -> float:
    """How much the contact force changes at the event (N): |F| 2 ms before it against
    10 ms after it."""
    i = int(contact.event_time * FS_FINE)
    before, after = contact.force[max(i - 4, 0)], contact.force[min(i + 20, len(contact.force) - 1)]
    return float(abs(np.linalg.norm(before) - np.linalg.norm(after)))


@dataclass(frozen=True)
class Cycle:
    """One guarded motion: its contact, the model's event sample and the label set on it."""

    contact: Contact
    model_index: int
    label_index: int
    decoy: hard.Decoy | None


def _contact(motion: str, part_params, protocol: str, rngs, difficult: bool) -> Contact:
    if motion == "snap":
        run = snap.draw_run(rngs[0], protocol)
        if difficult:
            run = hard.longer_snap_run(run, rngs[4], protocol)
        return snap.snap_contact(part_params, run)
    run = slide.draw_run(rngs[0], protocol)
    if difficult:
        run = hard.longer_slide_run(run, rngs[4], protocol)
    return slide.slide_contact(part_params, run, rngs[1])


def simulate_cycle(motion: str, part_params, protocol: str, rngs, difficult: bool) -> Cycle:
    """One guarded motion; hard: with a decoy in about a third of them and a jittered label."""
    contact = _contact(motion, part_params, protocol, rngs, difficult)
    index = event_index(contact)
    if not difficult:
        return Cycle(contact, index, index, None)
    decoy = hard.draw_decoy(rngs[4], contact.event_time, event_size(contact))
    if decoy is not None:
        contact = hard.with_decoy(contact, decoy)
    return Cycle(contact, index, hard.operator_label(index, rngs[4], contact.n_samples), decoy)


def read(contact: Contact, sensor: str, rngs, difficult: bool, arm: Arm | None) -> np.ndarray:
    """The recording of ``contact`` by ``sensor`` (``ft+joints``: F/T then joint torques)."""
    ft_args = (FT_NOISE_HARD, FT_DRIFT_HARD) if difficult else ()
    if sensor == "ft":
        return ft_reading(contact, rngs[2], *ft_args)
    if sensor == "joints":
        return joint_reading(contact, rngs[2], arm)
    return np.hstack([ft_reading(contact, rngs[2], *ft_args), joint_reading(contact, rngs[3], arm)])


def _validate(motion: str, parts: int, per_part: int, seed, sensor: str, difficulty: str):
    if motion not in MOTIONS:
        raise ValueError(f"motion must be one of {MOTIONS}, got {motion!r}")
    if sensor not in SENSORS:
        raise ValueError(f"sensor must be one of {SENSORS}, got {sensor!r}")
    if difficulty not in DIFFICULTIES:
        raise ValueError(f"difficulty must be one of {DIFFICULTIES}, got {difficulty!r}")
    if parts < 1 or per_part < 1:
        raise ValueError("parts and per_part must be ≥ 1")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")


def _log_cycles(motion, part_params, protocol, seed, sensor, p, r, difficult) -> list[Cycle]:
    """Whole cycles (each with its retract and idle time) filling ``LOG_SECONDS``."""
    cycles, total = [], 0
    while True:
        rngs = _recording_rngs(seed, motion, sensor, p, r, len(cycles) + 1)
        cycle = simulate_cycle(motion, part_params, protocol, rngs, difficult)
        contact, samples = longlog.with_retract(cycle.contact, rngs[3])
        if cycles and total + samples + 1 > longlog.LOG_SECONDS * FS:
            return cycles
        cycles.append(Cycle(contact, total + cycle.model_index, total + cycle.label_index,
                            cycle.decoy))
        total += samples


def part(motion: str, seed: int, p: int, difficult: bool) -> tuple[object, Arm | None]:
    """Part ``p``'s switch (a ``Latch`` or ``Surface``) and, if hard, its arm posture."""
    params = (snap.draw_latch if motion == "snap" else slide.draw_surface)(
        _part_rng(seed, motion, p)
    )
    if not difficult:
        return params, None
    rng = _hard_part_rng(seed, motion, p)
    widen = hard.widen_latch if motion == "snap" else hard.widen_surface
    return widen(params, rng), hard_arm(rng)


def recording_cycles(motion: str, part_params, protocol: str, seed: int, p: int, r: int,
                     difficult: bool, long_log: bool
                     ) -> tuple[list[Cycle], Contact, list[np.random.Generator]]:
    """Recording ``r`` of part ``p``: its cycles (event samples in the recording), the
    contact the sensors record and the random streams of the sensors."""
    if long_log:
        cycles = _log_cycles(motion, part_params, protocol, seed, protocol, p, r, difficult)
        return cycles, longlog.chain([c.contact for c in cycles]), _recording_rngs(
            seed, motion, protocol, p, r, 0)
    rngs = _recording_rngs(seed, motion, protocol, p, r)
    cycle = simulate_cycle(motion, part_params, protocol, rngs, difficult)
    return [cycle], cycle.contact, rngs


def simulate(
    motion: str = "snap",
    *,
    parts: int = 12,
    per_part: int = 5,
    seed: int = 0,
    sensor: str = "ft",
    difficulty: str = "default",
    long_log: bool = False,
) -> Dataset:
    """Simulate ``parts`` × ``per_part`` recordings of the snap or slide motion at 250 Hz.

    ``sensor="ft"``: the 6-channel force/torque sensor beneath the fixture (S; Fx, Fy, Fz in
    N, Tx, Ty, Tz in N·m); ``"joints"``: the 7 joint torques τ1..τ7 of the robot (K, N·m),
    with K's slower approach (a few seconds before the event); ``"ft+joints"``: 13 channels,
    Fx..Tz then tau1..tau7, the robot's joint torques recorded during S's motion (the F/T
    channels are exactly those of ``"ft"`` with the same arguments).
    Recording ``partPP_recR`` belongs to group ``partPP`` and holds one event labelled
    ``motion`` at the sample where the latch releases (snap) or the switch drops into the
    slot (slide), taken from the model state.

    ``difficulty="hard"``: a harder, more realistic set (see ``core.simulation.hard``):
    sensor noise at datasheet level (F/T: ~0.06 N Fx/Fy, ~0.09 N Fz, ~1 mN·m, twice the
    drift; joints: a servo passing the snap as a 1–2 sample step of 3–21× the noise on two
    joints, 3.5× the default noise, stronger ripple and friction, per-part posture and
    gravity), wider part-to-part stiffness and friction, longer approaches, a decoy
    contact (a build-up and release or a tap of the event's own size, at a random earlier
    time) in about a third of the recordings, and the label within ±2 samples of the model
    instant (an operator's label).

    ``long_log=True``: each recording is one continuous log of at most 10 s holding as many
    whole cycles of its part as fit (approach, event, stop, a 0.04–0.08 s retract and a
    0.02–0.1 s idle time), one event per cycle, offsets and drift carried across the log:
    with ``ft``/``ft+joints`` about 11 snap or 8 slide events per recording (hard, with its
    longer approaches: 4–7), with ``joints`` 2–4 (hard: 2–3); e.g. ``parts=12,
    per_part=15``: 180 logs of 9–10 s holding ~1,950 snap events.

    Every random stream derives from ``numpy.random.SeedSequence`` keyed by the seed,
    motion, sensor, part and recording (and cycle): the same arguments give bit-identical
    data, and part k is the same switch whatever ``parts`` is.
    """
    _validate(motion, parts, per_part, seed, sensor, difficulty)
    difficult = difficulty == "hard"
    channels = {"ft": FT_CHANNELS, "joints": JOINT_CHANNELS}.get(sensor,
                                                                 FT_CHANNELS + JOINT_CHANNELS)
    protocol = "joints" if sensor == "joints" else "ft"
    width = max(2, len(str(parts)))
    recordings = []
    for p in range(1, parts + 1):
        part_params, arm = part(motion, seed, p, difficult)
        group = f"part{p:0{width}d}"
        for r in range(1, per_part + 1):
            cycles, contact, rngs = recording_cycles(motion, part_params, protocol, seed, p, r,
                                                     difficult, long_log)
            data = read(contact, sensor, rngs, difficult, arm)
            assert data.shape[0] == contact.n_samples
            recordings.append(
                Recording(
                    name=f"{group}_rec{r}",
                    data=data,
                    channels=channels,
                    sample_rate_hz=FS,
                    group=group,
                    events=tuple(Event(motion, c.label_index) for c in cycles),
                )
            )
    suffix = ("-hard" if difficult else "") + ("-longlog" if long_log else "")
    return Dataset(tuple(recordings), name=f"simulated-{motion}-{sensor}-seed{seed}{suffix}")


__all__ = ["simulate"]
