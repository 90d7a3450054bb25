"""``simulate``: datasets of guarded motions with one labelled transient each (S, K)."""

from __future__ import annotations

import numpy as np

from ..recordings import Dataset, Event, Recording
from . import slide, snap
from .common import FS, Contact
from .sensors import FT_CHANNELS, JOINT_CHANNELS, ft_reading, joint_reading

MOTIONS = ("snap", "slide")
SENSORS = ("ft", "joints")
_MOTION_CODE = {"snap": 1, "slide": 2}
_SENSOR_CODE = {"ft": 1, "joints": 2}
_PART, _RECORDING = 0, 1  # stream kinds


def _part_rng(seed: int, motion: str, part: int) -> np.random.Generator:
    """A part's physical parameters: the same switch whichever sensor records it."""
    return np.random.default_rng(np.random.SeedSequence([seed, _MOTION_CODE[motion], _PART, part]))


def _recording_rngs(seed: int, motion: str, sensor: str, part: int, rec: int):
    """Independent streams for one recording's motion variation and its sensor."""
    ss = np.random.SeedSequence(
        [seed, _MOTION_CODE[motion], _RECORDING, _SENSOR_CODE[sensor], part, rec]
    )
    return [np.random.default_rng(s) for s in ss.spawn(3)]


def event_index(contact: Contact) -> int:
    """The first output sample at or after the release/drop instant of the model state."""
    released = np.arange(contact.n_samples) * (1.0 / FS) >= contact.event_time
    return int(np.argmax(released))


def _contact(motion: str, part_params, sensor: str, rngs) -> Contact:
    if motion == "snap":
        return snap.snap_contact(part_params, snap.draw_run(rngs[0], sensor))
    return slide.slide_contact(part_params, slide.draw_run(rngs[0], sensor), rngs[1])


def simulate(
    motion: str = "snap",
    *,
    parts: int = 12,
    per_part: int = 5,
    seed: int = 0,
    sensor: str = "ft",
) -> Dataset:
    """Simulate ``parts`` × ``per_part`` recordings of the snap or slide motion at 250 Hz.

    ``sensor="ft"``: the 6-channel force/torque sensor beneath the fixture (S; Fx, Fy, Fz in
    N, Tx, Ty, Tz in N·m); ``"joints"``: the 7 joint torques τ1..τ7 of the robot (K, N·m),
    with K's slower approach (a few seconds before the event). Recording ``partPP_recR``
    belongs to group ``partPP`` and holds one event labelled ``motion`` at the sample where
    the latch releases (snap) or the switch drops into the slot (slide), taken from the
    model state. Every random stream derives from ``numpy.random.SeedSequence`` keyed by
    the seed, motion, sensor, part and recording: the same arguments give bit-identical
    data, and part k is the same switch whatever ``parts`` is.
    """
    if motion not in MOTIONS:
        raise ValueError(f"motion must be one of {MOTIONS}, got {motion!r}")
    if sensor not in SENSORS:
        raise ValueError(f"sensor must be one of {SENSORS}, got {sensor!r}")
    if parts < 1 or per_part < 1:
        raise ValueError("parts and per_part must be ≥ 1")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    channels = FT_CHANNELS if sensor == "ft" else JOINT_CHANNELS
    read = ft_reading if sensor == "ft" else joint_reading
    draw_part = snap.draw_latch if motion == "snap" else slide.draw_surface
    width = max(2, len(str(parts)))
    recordings = []
    for p in range(1, parts + 1):
        part_params = draw_part(_part_rng(seed, motion, p))
        group = f"part{p:0{width}d}"
        for r in range(1, per_part + 1):
            rngs = _recording_rngs(seed, motion, sensor, p, r)
            contact = _contact(motion, part_params, sensor, rngs)
            data = read(contact, rngs[2])
            assert data.shape[0] == contact.n_samples
            recordings.append(
                Recording(
                    name=f"{group}_rec{r}",
                    data=data,
                    channels=channels,
                    sample_rate_hz=FS,
                    group=group,
                    events=(Event(motion, event_index(contact)),),
                )
            )
    return Dataset(tuple(recordings), name=f"simulated-{motion}-{sensor}-seed{seed}")


__all__ = ["simulate"]
