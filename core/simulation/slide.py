"""The slide motion (S Fig. 5): the switch slides along the box top until it drops into the slot.

The tool lowers the switch onto the surface; from touch-down a force loop (2nd order, f_c,
ζ_c) keeps lowering the tool, compressing the vertical grasp compliance k_z, until the
normal force F_z = k_z·(z_tool − z_switch) settles at its set-point F_n. A guarded motion
drives the tool along x at a commanded speed through a lateral grasp compliance k_x.
Starting at rest, the switch first sticks (static friction μ_s·F_z) while the grasp deflects,
breaks away, and slides with Coulomb + viscous friction F_x = μ_k·(1 + texture)·F_z + c·v,
the texture being surface waviness plus a stick-slip sawtooth (slow build-up, sudden slip).

When the switch centre passes the slot it drops in by the slot depth d within a few ms:
the grasp spring extends, so the normal force falls by k_z·d (to ρ_z·F_n, ρ_z ≈ 0.4–0.6),
friction falls with it, the switch tilts onto its trailing edge (the contact point moves
back by half the switch length, a change of lever arm that shows in the torques), and the
trailing edge scraping down the slot corner gives a short, mostly forward kick. The force
loop then lowers the tool by d (critically damped, time constant τ_r) and F_n recovers
within ~0.1 s. The switch slides on across the clearance c until it meets the far edge,
where F_x rises steeply with the series stiffness k_x·k_e/(k_x + k_e) until the original
guarded-motion threshold stops the robot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .common import (
    DT_FINE,
    Contact,
    coloured_noise,
    fine_time,
    half_sine,
    loop_response,
    ramp_time,
    ramp_travel,
    ramp_velocity,
    recording_length,
    signed,
    smoothstep,
    stick_slip,
    texture,
    uniform,
)

SET_POINT = 4.0  # N, normal force set-point of the force loop
STOP_FORCE = 6.0  # N, the guarded motion's own stop threshold on the x force
AFTER_EVENT = 0.32  # s
TIP_BELOW_TCP = 0.03  # m, switch bottom below the tool centre point
LOWERING_SPEED = 5e-3  # m/s, z speed before touch-down
SPEED = {"ft": 8e-3, "joints": 2.5e-3}  # m/s, commanded sliding speed
TOUCH = {"ft": (0.11, 0.16), "joints": (0.3, 0.6)}  # s, lowering before touch-down
# s, from touch-down to the start of the x motion; negative: the slide is already under way
# when the switch touches down (K's recordings are cut from a motion in progress)
MOVE_DELAY = {"ft": (0.05, 0.1), "joints": (-0.2, -0.1)}
SLOT_DISTANCE = {"ft": (2.2e-3, 4.0e-3), "joints": (3.0e-3, 5.0e-3)}  # m, start → slot


@dataclass(frozen=True)
class Surface:
    """A switch on its box (one part): friction pair, slot geometry, fixed over recordings."""

    static_friction: float  # μ_s
    kinetic_friction: float  # μ_k on the box top
    slot_friction: float  # μ_k on the slot bottom
    viscous: float  # N·s/m
    tex_amp: np.ndarray  # relative friction texture (3 sinusoids)
    tex_wavelength: np.ndarray  # m
    tex_phase: np.ndarray  # rad
    slip_amp: float  # relative stick-slip sawtooth
    slip_wavelength: float  # m
    skew: float  # F_y per unit F_z (switch pressed against a side face)
    depth: float  # m, slot depth d
    fall_time: float  # s, the switch dropping on the extending grasp spring
    half_length: float  # m, contact point shift while the switch rests on its trailing edge
    kick: float  # forward kick, fraction of F_n
    kick_angle: float  # rad, its direction in the xy plane (around +x)
    kick_width: float  # s
    clearance: float  # m, slot clearance ahead of the switch
    edge_stiffness: float  # N/m
    edge_angle: float  # rad, edge normal against x (gives F_y at the edge)


@dataclass(frozen=True)
class SlideRun:
    """One recording's variation."""

    speed: float  # m/s
    touch_time: float  # s
    move_delay: float  # s, from touch-down to the start of the x motion (< 0: before)
    accel_time: float  # s
    slot_distance: float  # m, switch travel until it is over the slot
    set_point: float  # N, achieved normal force
    loop_freq: float  # Hz, force loop
    loop_damping: float
    recovery: float  # s, τ_r of the force loop following the drop
    ripple: float  # relative normal force ripple of the loop
    grip_stiffness: float  # N/m, lateral grasp compliance k_x
    grip_z: float  # N/m, vertical grasp compliance k_z
    misalignment: float  # rad, sliding direction against the box x axis
    offset: np.ndarray  # (2,) m, contact point (y offset; x start relative to the slot)
    slip_phase: float
    tail: float  # s


def draw_surface(rng: np.random.Generator) -> Surface:
    """Parameters of one switch/box pair."""
    mu_s = uniform(rng, 0.38, 0.5)
    mu_k = mu_s * uniform(rng, 0.65, 0.8)
    return Surface(
        static_friction=mu_s,
        kinetic_friction=mu_k,
        slot_friction=mu_k * uniform(rng, 0.85, 1.15),
        viscous=uniform(rng, 5.0, 20.0),
        tex_amp=rng.uniform(0.01, 0.03, 3),
        tex_wavelength=rng.uniform(0.2e-3, 1.0e-3, 3),
        tex_phase=rng.uniform(0, 2 * np.pi, 3),
        slip_amp=uniform(rng, 0.02, 0.05),
        slip_wavelength=uniform(rng, 0.3e-3, 0.7e-3),
        skew=signed(rng, 0.05, 0.2),
        depth=uniform(rng, 0.28e-3, 0.36e-3),
        fall_time=uniform(rng, 2.5e-3, 5e-3),
        half_length=uniform(rng, 6e-3, 9e-3),
        kick=uniform(rng, 0.08, 0.16),
        kick_angle=uniform(rng, -0.5, 0.5),
        kick_width=uniform(rng, 2e-3, 4e-3),
        clearance=uniform(rng, 0.4e-3, 0.9e-3),
        edge_stiffness=uniform(rng, 40e3, 80e3),
        edge_angle=np.deg2rad(signed(rng, 0.0, 5.0)),
    )


def draw_run(rng: np.random.Generator, sensor: str) -> SlideRun:
    """One recording's variation; speed and timing follow the sensor's protocol."""
    return SlideRun(
        speed=SPEED[sensor] * uniform(rng, 0.85, 1.15),
        touch_time=uniform(rng, *TOUCH[sensor]),
        move_delay=uniform(rng, *MOVE_DELAY[sensor]),
        accel_time=uniform(rng, 0.03, 0.06),
        slot_distance=uniform(rng, *SLOT_DISTANCE[sensor]),
        set_point=SET_POINT * uniform(rng, 0.95, 1.05),
        loop_freq=uniform(rng, 3.0, 4.5),
        loop_damping=uniform(rng, 0.55, 0.7),
        recovery=uniform(rng, 0.02, 0.03),
        ripple=uniform(rng, 0.01, 0.025),
        grip_stiffness=uniform(rng, 6e3, 10e3),
        grip_z=uniform(rng, 5e3, 6.5e3),
        misalignment=np.deg2rad(rng.normal(0.0, 2.0)),
        offset=rng.normal(0.0, 1e-3, 2),
        slip_phase=uniform(rng, 0, 1),
        tail=uniform(rng, 0.04, 0.08),
    )


def normal_force(t: np.ndarray, run: SlideRun) -> np.ndarray:
    """F_z (N) of the force loop from touch-down, entered at the rate k_z·v of the lowering."""
    rate = run.grip_z * LOWERING_SPEED / run.set_point
    shape = loop_response(t, run.touch_time, run.loop_freq, run.loop_damping, rate)
    return run.set_point * shape


def drop(t: np.ndarray, t_drop: float, surface: Surface, run: SlideRun):
    """The switch's fall into the slot and the tool following it, both as fractions of d.

    Returns (fallen, followed): the switch falls within ``fall_time``; the tool follows
    critically damped, 1 − (1 + τ/τ_r)·e^(−τ/τ_r) from the landing on.
    """
    fallen = smoothstep(t, t_drop, surface.fall_time)
    tau = np.clip(t - t_drop - surface.fall_time, 0.0, None) / run.recovery
    followed = np.where(t >= t_drop + surface.fall_time, 1 - (1 + tau) * np.exp(-tau), 0.0)
    return fallen, followed


def breakaway_index(t, along, f_cmd, start, surface: Surface, run: SlideRun):
    """Fine index from which the switch slides, and the grasp force k_x·X while it sticks.

    Starting at rest on the surface, it sticks until k_x·X exceeds μ_s·F_z; touching down
    while already moving, it slides (kinetic friction) from the start of the x motion.
    """
    if start >= run.touch_time:
        grasp = run.grip_stiffness * along
        stuck = grasp < surface.static_friction * f_cmd
        return int(np.argmax(~stuck & (t > start))), grasp
    return int(np.argmax(t >= start)), np.zeros_like(t)


def friction(t, position, fz, speed, grasp, i_break, t_drop, surface: Surface,
             run: SlideRun) -> np.ndarray:
    """F_x (N) of the surface: the grasp force while stuck, then Coulomb + viscous friction
    μ·(1 + texture + stick-slip)·F_z + c·v (μ_k on the top, μ_k2 in the slot), blended over
    3 ms at the breakaway; zero before touch-down."""
    rel = texture(position, surface.tex_amp, surface.tex_wavelength, surface.tex_phase)
    rel = rel + stick_slip(position, surface.slip_amp, surface.slip_wavelength, run.slip_phase)
    mu = np.where(t < t_drop, surface.kinetic_friction, surface.slot_friction) * (1 + rel)
    sliding = mu * fz + surface.viscous * speed
    blend = smoothstep(t, float(t[i_break]), 3e-3)
    fx = np.where(t < t[i_break], grasp, (1 - blend) * grasp[i_break] + blend * sliding)
    return np.where(t > run.touch_time, fx, 0.0)


def slide_contact(surface: Surface, run: SlideRun, rng: np.random.Generator) -> Contact:
    """Contact wrench, geometry and the drop instant of one slide recording."""
    v, acc, k_x = run.speed, run.accel_time, run.grip_stiffness
    start = run.touch_time + run.move_delay
    mu_k, mu_2 = surface.kinetic_friction, surface.slot_friction
    lag = mu_k * run.set_point / k_x  # sliding: the switch lags the tool by μ_k·F_n/k_x
    t_drop_est = ramp_time(run.slot_distance + lag, v, start, acc)
    k_eff = k_x * surface.edge_stiffness / (k_x + surface.edge_stiffness)
    to_edge = run.slot_distance + surface.clearance + mu_2 * run.set_point / k_x
    to_stop = to_edge + (STOP_FORCE - mu_2 * run.set_point) / k_eff
    t_stop = ramp_time(to_stop, v, start, acc)
    n = recording_length(t_drop_est, t_stop, run.tail, AFTER_EVENT + 0.02)
    t = fine_time(n)

    along = ramp_travel(t, v, start, acc, t_stop)
    speed = ramp_velocity(t, v, start, acc, t_stop)
    f_loop = normal_force(t, run)
    ripple = np.where(t > run.touch_time, coloured_noise(rng, len(t), run.ripple, 10.0), 0.0)
    f_cmd = f_loop * (1 + ripple)

    i_break, grasp = breakaway_index(t, along, f_cmd, start, surface, run)
    loaded = np.clip(f_cmd / run.set_point, 0.0, 1.0)
    position = np.where(t >= t[i_break], np.clip(along - lag * loaded, 0.0, None), 0.0)
    i_drop = int(np.argmax(position >= run.slot_distance))
    if position[i_drop] < run.slot_distance:
        raise RuntimeError("the switch never reached the slot")  # cannot happen by design
    t_drop = float(t[i_drop])

    fallen, followed = drop(t, t_drop, surface, run)
    lost = fallen - followed  # grasp spring extension, as a fraction of d
    fz = f_cmd - run.grip_z * surface.depth * lost
    fx = friction(t, position, fz, speed, grasp, i_break, t_drop, surface, run)
    edge = k_eff * np.clip(along - to_edge, 0.0, None)
    kick = surface.kick * run.set_point * half_sine(t, t_drop, surface.kick_width)
    fx = fx + edge + kick * np.cos(surface.kick_angle)
    fy = (
        surface.skew * fz
        + fx * np.tan(run.misalignment)
        + edge * np.tan(surface.edge_angle)
        + kick * np.sin(surface.kick_angle)
    )
    force = np.column_stack([fx, fy, fz])

    shift = -surface.half_length * lost  # resting on the trailing edge until F_n recovers
    point = np.column_stack([
        position - run.slot_distance + run.offset[0] + shift,
        np.full(len(t), run.offset[1]),
        np.zeros(len(t)),
    ])
    lever = np.column_stack([shift, np.zeros(len(t)), np.full(len(t), TIP_BELOW_TCP)])
    # tool z: lowering, then compressing the grasp (F_z/k_z), then following the drop
    z_tool = f_loop / run.grip_z + surface.depth * followed
    velocity = np.column_stack([
        speed,
        np.zeros(len(t)),
        np.where(t < run.touch_time, LOWERING_SPEED, np.gradient(z_tool, DT_FINE)),
    ])
    moment = np.zeros((len(t), 3))
    return Contact(force, moment, point, lever, velocity, along, t_drop, n)
