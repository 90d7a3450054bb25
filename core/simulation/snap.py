"""The snap motion (S Fig. 2, K Fig. 1): the switch is pushed into the compliant latch of the box.

A guarded motion drives the tool down (feature z, into the box) at a commanded speed. The
tool holds the switch through a compliant grasp (stiffness k_g). After a free approach the
switch meets the two latch arms on their lead-in ramp (angle α): to pass, the arms must
deflect by the overlap h, which takes a switch travel h/tan α. The arms push back with a
normal force N = k_arm·δ·(1 + s·δ/h) (δ = deflection, s = stiffening); with Coulomb friction
μ on the ramp the force along z is F = N·(tan α + μ)/(1 − μ·tan α). The grasp and the latch
are in series: the commanded travel is X = x + F(x)/k_g (quasi-static equilibrium), so the
force builds up over the whole push and reaches the snap force F_snap = F(h/tan α).

At the release the arms slide over the catch edge within ~2 ms: the force drops to the
residual ρ·F_snap of the arms resting on the switch body, the asymmetric arms give a short
lateral kick, and the stored energy rings the fixture modes (see ``sensors``). The switch
jumps by (1 − ρ)·F_snap/k_g, then moves with the tool until it meets the bottom of the box,
a gap g beyond the release depth; there the force rises steeply with the series stiffness
k_g·k_b/(k_g + k_b) until the original guarded-motion threshold stops the robot. That steep
rise is what a plain force threshold detects, tens to hundreds of ms after the snap.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .common import (
    Contact,
    fine_time,
    half_sine,
    ramp_time,
    ramp_travel,
    ramp_velocity,
    recording_length,
    smoothstep,
    stick_slip,
    texture,
    uniform,
)

STOP_FORCE = 25.0  # N, the guarded motion's own (robust) stop threshold on the z force
AFTER_EVENT = 0.32  # s, recordings continue at least this long after the snap
CONTACT_DEPTH = 0.006  # m, latch catch below the box top (z of the contact point)
TIP_BELOW_TCP = 0.025  # m, contact point below the tool centre point, along z
# the box design: its latch arms push the switch sideways (lateral force per unit arm force)
# and twist it (moment arms, m) the same way on every box, give or take the part's spread
ARM_ASYMMETRY = np.array([0.15, -0.1])
MOMENT_ARMS = np.array([1.0e-3, -1.5e-3, 0.5e-3])
SPEED = {"ft": 4.5e-3, "joints": 1.5e-3}  # m/s, commanded speed (K II-B: 1.5 mm/s)
APPROACH = {"ft": (0.12, 0.22), "joints": (1.0, 1.8)}  # s, free motion before the latch
# s, the motion started this long before the recording: S records the guarded motion from
# its start; K cuts its windows from a longer motion already under way
LEAD = {"ft": 0.0, "joints": 1.0}


@dataclass(frozen=True)
class Latch:
    """A switch in its box (one part, S: one of the 12 switches): fixed over its recordings."""

    arm_stiffness: float  # N/m, both latch arms, normal to the ramp
    ramp_angle: float  # rad, lead-in ramp angle α
    friction: float  # arm/ramp Coulomb friction coefficient μ
    overlap: float  # m, arm deflection h needed to pass the catch
    stiffening: float  # relative stiffness increase at full deflection
    tex_amp: np.ndarray  # relative friction texture along the ramp (3 sinusoids)
    tex_wavelength: np.ndarray  # m
    tex_phase: np.ndarray  # rad
    slip_amp: float  # relative stick-slip sawtooth amplitude
    slip_wavelength: float  # m
    residual: float  # ρ: fraction of the arm force left after the release
    asymmetry: np.ndarray  # (2,) lateral force (Fx, Fy) per unit arm normal force (design + spread)
    moment_arms: np.ndarray  # (3,) m, contact moment per unit arm normal force
    kick: float  # lateral release kick, fraction of the arm force at release
    kick_angle: float  # rad, its direction in the xy plane
    kick_width: float  # s
    release_time: float  # s, arms sliding over the catch edge
    gap: float  # m, release depth → bottom of the box
    bottom_stiffness: float  # N/m


@dataclass(frozen=True)
class SnapRun:
    """One recording's variation: commanded speed, grasp, pose and timing."""

    speed: float  # m/s
    lead: float  # s, motion under way before the recording starts
    approach_time: float  # s, from the recording start to touching the latch
    accel_time: float  # s, velocity ramp of the guarded motion
    grip_stiffness: float  # N/m, k_g
    friction_scale: float  # run-to-run friction variation
    slip_phase: float  # where on its stick-slip cycle the ramp contact starts
    tilt: np.ndarray  # (2,) rad, misalignment: lateral share of the z force
    offset: np.ndarray  # (2,) m, contact point relative to the slot centre
    tail: float  # s, recorded after the robot stopped


def draw_latch(rng: np.random.Generator) -> Latch:
    """Parameters of one switch/box pair, from the ranges of a plastic snap-fit."""
    return Latch(
        arm_stiffness=uniform(rng, 16e3, 22e3),
        ramp_angle=np.deg2rad(uniform(rng, 28.0, 34.0)),
        friction=uniform(rng, 0.18, 0.26),
        overlap=uniform(rng, 0.55e-3, 0.65e-3),
        stiffening=uniform(rng, 0.0, 0.2),
        tex_amp=rng.uniform(0.004, 0.015, 3),
        tex_wavelength=rng.uniform(0.05e-3, 0.3e-3, 3),
        tex_phase=rng.uniform(0, 2 * np.pi, 3),
        slip_amp=uniform(rng, 0.02, 0.05),
        slip_wavelength=uniform(rng, 0.12e-3, 0.25e-3),
        residual=uniform(rng, 0.4, 0.6),
        asymmetry=ARM_ASYMMETRY + rng.uniform(-0.08, 0.08, 2),
        moment_arms=MOMENT_ARMS + rng.uniform(-0.7e-3, 0.7e-3, 3),
        kick=uniform(rng, 0.05, 0.12),
        kick_angle=uniform(rng, 0, 2 * np.pi),
        kick_width=uniform(rng, 1.5e-3, 3e-3),
        release_time=uniform(rng, 1e-3, 2.5e-3),
        gap=uniform(rng, 0.45e-3, 0.85e-3),
        bottom_stiffness=uniform(rng, 150e3, 300e3),
    )


def draw_run(rng: np.random.Generator, sensor: str) -> SnapRun:
    """One recording's variation; the speed and approach follow the sensor's protocol."""
    return SnapRun(
        speed=SPEED[sensor] * uniform(rng, 0.85, 1.15),
        lead=LEAD[sensor],
        approach_time=uniform(rng, *APPROACH[sensor]),
        accel_time=uniform(rng, 0.02, 0.05),
        grip_stiffness=uniform(rng, 40e3, 60e3),
        friction_scale=uniform(rng, 0.95, 1.05),
        slip_phase=uniform(rng, 0, 1),
        tilt=rng.normal(0.0, 0.02, 2),
        offset=rng.normal(0.0, 1e-3, 2),
        tail=uniform(rng, 0.04, 0.08),
    )


def latch_curve(latch: Latch, run: SnapRun, points: int = 1200):
    """The latch's quasi-static characteristic over the switch travel x ∈ [0, h/tan α].

    Returns x (m), the z force F(x) (N), the arms' normal force N(x) (N) and the commanded
    travel X(x) = x + F(x)/k_g (m) that holds the switch at x; stick-slip makes X(x) locally
    non-monotone, so its running maximum is returned (the switch jumps where it dips).
    """
    tan_a = np.tan(latch.ramp_angle)
    x = np.linspace(0.0, latch.overlap / tan_a, points)
    deflection = x * tan_a
    normal = latch.arm_stiffness * deflection * (1 + latch.stiffening * deflection / latch.overlap)
    rel = texture(x, latch.tex_amp, latch.tex_wavelength, latch.tex_phase)
    rel = rel + stick_slip(x, latch.slip_amp, latch.slip_wavelength, run.slip_phase)
    mu = latch.friction * run.friction_scale * (1 + rel)
    force = normal * (tan_a + mu) / (1 - mu * tan_a)
    travel = np.maximum.accumulate(x + force / run.grip_stiffness)
    return x, force, normal, travel


def snap_contact(latch: Latch, run: SnapRun) -> Contact:
    """Contact wrench, geometry and the release instant of one snap recording."""
    x, force, normal, travel = latch_curve(latch, run)
    f_snap, n_snap, x_snap = force[-1], normal[-1], x[-1]
    k_g = run.grip_stiffness
    k_eff = k_g * latch.bottom_stiffness / (k_g + latch.bottom_stiffness)
    f_res = latch.residual * f_snap
    to_bottom = x_snap + latch.gap + f_res / k_g  # commanded travel at bottom contact
    to_stop = to_bottom + (STOP_FORCE - f_res) / k_eff
    v, acc, t0 = run.speed, run.accel_time, -run.lead
    start = float(ramp_travel(np.array(run.approach_time), v, t0, acc))  # travel at contact
    t_release = ramp_time(start + travel[-1], v, t0, acc)
    t_stop = ramp_time(start + to_stop, v, t0, acc)
    n = recording_length(t_release, t_stop, run.tail, AFTER_EVENT)

    t = fine_time(n)
    along = ramp_travel(t, v, t0, acc, t_stop)
    rel = along - start
    x_pre = np.interp(np.clip(rel, 0.0, travel[-1]), travel, x)
    f_pre = np.where(rel > 0, np.interp(x_pre, x, force), 0.0)
    n_pre = np.interp(x_pre, x, normal)
    f_post = f_res + k_eff * np.clip(rel - to_bottom, 0.0, None)
    w = smoothstep(t, t_release, latch.release_time)
    fz = (1 - w) * f_pre + w * f_post
    arms = (1 - w) * n_pre + w * latch.residual * n_snap
    kick = latch.kick * n_snap * half_sine(t, t_release, latch.kick_width)
    direction = np.array([np.cos(latch.kick_angle), np.sin(latch.kick_angle)])
    lateral = (
        arms[:, None] * latch.asymmetry + fz[:, None] * run.tilt + kick[:, None] * direction
    )
    force3 = np.column_stack([lateral, fz])
    moment = arms[:, None] * latch.moment_arms
    point = np.broadcast_to(np.array([*run.offset, CONTACT_DEPTH]), (len(t), 3))
    lever = np.broadcast_to(np.array([0.0, 0.0, TIP_BELOW_TCP]), (len(t), 3))
    velocity = np.zeros((len(t), 3))
    velocity[:, 2] = ramp_velocity(t, v, t0, acc, t_stop)
    return Contact(force3, moment, point, lever, velocity, along, t_release, n)
