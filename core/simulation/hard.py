"""``difficulty="hard"``: what makes real recordings harder than the default simulator.

The default parameters describe one careful lab setup. Recordings from other cells differ:
parts from several batches (wider stiffness and friction spread, weaker latches), longer
approach phases, the tool brushing the box edge on the way in (a *decoy*: a short contact
that builds up and lets go, or a tap, of the snap's size, before the event), an operator's
label within ±2 samples of the model instant, and sensors at their datasheet noise. These
functions take the default draws and widen them from a separate random stream, so the
default data stays bit-identical.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .common import Contact, fine_time, half_sine, smoothstep, uniform
from .slide import SlideRun, Surface
from .snap import Latch, SnapRun

DECOY_SHARE = 1 / 3  # recordings holding a decoy contact before the event
LABEL_JITTER = 2  # samples, |label − model instant| ≤ this
# s, free motion before the latch (snap) / lowering before touch-down (slide)
SNAP_APPROACH = {"ft": (0.45, 1.3), "joints": (1.6, 3.0)}
SLIDE_TOUCH = {"ft": (0.3, 0.9), "joints": (0.6, 1.6)}
SLIDE_SLOT = {"ft": (3.0e-3, 7.0e-3), "joints": (4.0e-3, 7.0e-3)}  # m, start → slot
DECOY_MARGIN = (0.12, 0.15)  # s, a decoy ends ≥ 0.15 s before the event, starts ≥ 0.12 s in


@dataclass(frozen=True)
class Decoy:
    """A short contact at the box edge: force along ``direction`` at ``point`` (m, box frame)
    that builds up over ``build`` s from ``start`` to ``size`` N and lets go within
    ``release`` s (``tap``: a half-sine impact of width ``release`` instead)."""

    start: float
    build: float
    release: float
    size: float
    direction: np.ndarray
    point: np.ndarray
    tap: bool


def widen_latch(latch: Latch, rng: np.random.Generator) -> Latch:
    """A latch from a wider population: arm stiffness ×0.35–1.3, friction ×0.6–1.7, overlap
    ×0.7–1.15, residual 0.35–0.75 (weaker, more varied snaps)."""
    return replace(
        latch,
        arm_stiffness=latch.arm_stiffness * uniform(rng, 0.35, 1.3),
        friction=latch.friction * uniform(rng, 0.6, 1.7),
        overlap=latch.overlap * uniform(rng, 0.7, 1.15),
        residual=uniform(rng, 0.35, 0.75),
        slip_amp=latch.slip_amp * uniform(rng, 1.0, 3.0),
        bottom_stiffness=latch.bottom_stiffness * uniform(rng, 0.4, 1.2),
    )


def widen_surface(surface: Surface, rng: np.random.Generator) -> Surface:
    """A switch/box pair from a wider population: friction ×0.6–1.5, stronger texture and
    stick-slip, slot depth ×0.6–1.2, edge stiffness ×0.5–1.3."""
    scale = uniform(rng, 0.6, 1.5)
    return replace(
        surface,
        static_friction=surface.static_friction * scale,
        kinetic_friction=surface.kinetic_friction * scale,
        slot_friction=surface.slot_friction * scale * uniform(rng, 0.85, 1.15),
        tex_amp=surface.tex_amp * uniform(rng, 1.5, 3.0),
        slip_amp=surface.slip_amp * uniform(rng, 1.5, 3.0),
        depth=surface.depth * uniform(rng, 0.6, 1.2),
        edge_stiffness=surface.edge_stiffness * uniform(rng, 0.5, 1.3),
    )


def longer_snap_run(run: SnapRun, rng: np.random.Generator, sensor: str) -> SnapRun:
    """The same run with a longer free approach and a wider grasp stiffness."""
    return replace(
        run,
        approach_time=uniform(rng, *SNAP_APPROACH[sensor]),
        grip_stiffness=run.grip_stiffness * uniform(rng, 0.7, 1.3),
        friction_scale=run.friction_scale * uniform(rng, 0.9, 1.1),
    )


def longer_slide_run(run: SlideRun, rng: np.random.Generator, sensor: str) -> SlideRun:
    """The same run with a longer lowering, a longer slide before the slot, more ripple."""
    return replace(
        run,
        touch_time=uniform(rng, *SLIDE_TOUCH[sensor]),
        slot_distance=uniform(rng, *SLIDE_SLOT[sensor]),
        ripple=run.ripple * uniform(rng, 1.0, 2.0),
    )


def draw_decoy(rng: np.random.Generator, event_time: float, size: float) -> Decoy | None:
    """A decoy in about ``DECOY_SHARE`` of the recordings, of 0.6–1.4 × ``size`` (the
    event's own force change, N), at a uniformly random time before the event."""
    has = rng.random() < DECOY_SHARE
    build, release = uniform(rng, 0.02, 0.08), uniform(rng, 1e-3, 3e-3)
    latest = event_time - DECOY_MARGIN[1] - build - release
    start = uniform(rng, DECOY_MARGIN[0], max(latest, DECOY_MARGIN[0] + 1e-3))
    z = uniform(rng, 0.5, 1.0)
    heading = uniform(rng, 0.0, 2 * np.pi)
    lateral = np.sqrt(1 - z * z)
    direction = np.array([lateral * np.cos(heading), lateral * np.sin(heading), z])
    point = np.array([uniform(rng, -0.02, 0.02), uniform(rng, -0.02, 0.02), 0.0])
    decoy = Decoy(start, build, release, size * uniform(rng, 0.6, 1.4), direction, point,
                  tap=rng.random() < 0.3)
    return decoy if has and latest > DECOY_MARGIN[0] else None


def decoy_force(t: np.ndarray, decoy: Decoy) -> np.ndarray:
    """The decoy's force magnitude (N) on the fine grid: build-up then release, or a tap."""
    if decoy.tap:
        return decoy.size * half_sine(t, decoy.start + decoy.build, decoy.release)
    up = smoothstep(t, decoy.start, decoy.build)
    down = smoothstep(t, decoy.start + decoy.build, decoy.release)
    return decoy.size * up * (1 - down)


def with_decoy(contact: Contact, decoy: Decoy) -> Contact:
    """The contact plus the decoy's force at its own point: F + f·d, and the moment of that
    force about the contact point, M + (p_d − p) × f·d (so both sensors see its lever)."""
    t = fine_time(contact.n_samples)
    extra = decoy_force(t, decoy)[:, None] * decoy.direction
    moment = contact.moment + np.cross(decoy.point - contact.point, extra)
    return replace(contact, force=contact.force + extra, moment=moment)


def operator_label(index: int, rng: np.random.Generator, n_samples: int) -> int:
    """The label an operator sets: the model instant ± up to ``LABEL_JITTER`` samples."""
    return int(np.clip(index + rng.integers(-LABEL_JITTER, LABEL_JITTER + 1), 1, n_samples - 2))


