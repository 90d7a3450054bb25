"""Sensor models: the ATI force/torque sensor beneath the fixture (S) and the joint torques (K).

Both turn a :class:`~.common.Contact` (the wrench the switch exerts on the box, on the fine
grid) into a recording at 250 Hz with per-recording offsets, slow drift and white noise.
Units: N, N·m, s.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .common import FS, OVERSAMPLE, Contact, coloured_noise, oscillator, sample, uniform

FT_CHANNELS = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")
JOINT_CHANNELS = tuple(f"tau{j}" for j in range(1, 8))

# Fixture on the sensor: one damped mode per wrench component (box clamped in a fixture
# bolted on the sensor, on a table): Hz and damping ratios, varied ±4 % / ±10 % per recording.
FT_MODE_HZ = np.array([24.0, 27.0, 31.0, 29.0, 26.0, 38.0])
FT_DAMPING = np.array([0.24, 0.24, 0.27, 0.25, 0.25, 0.28])
FT_NOISE = np.array([0.04, 0.04, 0.06, 1.5e-3, 1.5e-3, 0.8e-3])  # N, N·m (white, per sample)
FT_BIAS = np.array([0.3, 0.3, 0.4, 0.01, 0.01, 0.005])  # per-recording offsets (std)
FT_DRIFT = np.array([0.1, 0.1, 0.15, 3e-3, 3e-3, 2e-3])  # per second (std of the slope)
GRAVITY_TORQUE = 0.12  # N·m, Ty offset: box and fixture weight off the sensor axis
BOX_HEIGHT = 0.05  # m, box top above the sensor origin

# A YuMi-like 7-joint arm (axes z, y, z, y, z, y, z; shoulder, upper arm, forearm, tool),
# in a pose with the tool pointing down at the fixture, 0.25 m in front of the shoulder.
ARM_AXES = "zyzyzyz"
ARM_LINKS = (0.0, 0.17, 0.0, 0.25, 0.0, 0.25, 0.0)  # m, along the local z before each joint
ARM_TOOL = 0.15  # m, last joint → tool centre point
ARM_POSE = np.array([1.299, 1.887, 1.81, -1.963, 1.981, -1.503, 0.0])  # rad
POSE_SPREAD = 0.02  # rad, per-recording variation of the pose
FEATURE_TO_BASE = np.diag([1.0, -1.0, -1.0])  # feature z points down, base z up
ARM_MODE_HZ = np.array([12.0, 14.0, 16.0, 18.0, 22.0, 26.0, 30.0])
ARM_DAMPING = 0.25
COULOMB = np.array([0.45, 0.45, 0.3, 0.3, 0.08, 0.08, 0.05])  # N·m
VISCOUS = np.array([2.0, 2.0, 1.5, 1.5, 0.8, 0.8, 0.4])  # N·m·s/rad
STRIBECK_VELOCITY = 1e-3  # rad/s, width of the smoothed Coulomb sign change
FRICTION_NOISE = (0.1, 0.25)  # std / τ_c on a moving joint, extra on a joint at rest
FRICTION_NOISE_HZ = 8.0  # bandwidth of the friction fluctuations
RIPPLE = np.array([0.05, 0.05, 0.04, 0.04, 0.02, 0.02, 0.01])  # N·m, harmonic-drive ripple
GEAR = 100.0
GRAVITY = np.array([0.0, -6.0, 1.2, -2.5, 0.3, -0.4, 0.0])  # N·m, gravity load in this pose
JOINT_NOISE = np.array([0.03, 0.03, 0.025, 0.025, 0.015, 0.015, 0.01])  # N·m
JOINT_BIAS, JOINT_DRIFT = 0.02, 0.01  # N·m offsets (std), N·m/s drift slope (std)

# difficulty "hard": an ATI Mini45-class sensor at its datasheet noise (~0.06 N in Fx/Fy,
# ~0.09 N in Fz, ~1 mN·m in the torques) with twice the drift of the lab sensor
FT_NOISE_HARD = np.array([0.06, 0.06, 0.09, 1.2e-3, 1.2e-3, 1.0e-3])
FT_DRIFT_HARD = 2 * FT_DRIFT


@dataclass(frozen=True)
class Arm:
    """The arm as a joint-torque sensor: posture, gravity load and the servo's imperfections.

    ``pose`` (rad) and ``gravity`` (N·m) hold for one part's fixture placement; the rest
    describe the robot. The default is K's arm, in one nominal posture."""

    pose: np.ndarray = field(default_factory=lambda: ARM_POSE)
    gravity: np.ndarray = field(default_factory=lambda: GRAVITY)
    mode_hz: np.ndarray = field(default_factory=lambda: ARM_MODE_HZ)
    damping: float = ARM_DAMPING
    coulomb: np.ndarray = field(default_factory=lambda: COULOMB)
    ripple: np.ndarray = field(default_factory=lambda: RIPPLE)
    noise: np.ndarray = field(default_factory=lambda: JOINT_NOISE)
    bias: float = JOINT_BIAS
    drift: float = JOINT_DRIFT


# difficulty "hard": the torque estimate from the motor currents of a lighter arm whose
# servo passes a step within 1–2 samples (fast, well damped loops), at real joint-torque
# noise, with stronger harmonic-drive ripple and friction; per part, the fixture sits
# elsewhere in the workspace, so posture (±0.12 rad per joint) and gravity load differ
HARD_POSE_SPREAD = 0.12  # rad
HARD_GRAVITY_SPREAD = np.array([0.5, 3.0, 1.0, 2.0, 0.4, 0.4, 0.1])  # N·m, std per part


def hard_arm(rng: np.random.Generator) -> Arm:
    """One part's arm for difficulty ``"hard"`` (its posture and gravity load)."""
    return Arm(
        pose=ARM_POSE + rng.normal(0.0, HARD_POSE_SPREAD, 7),
        gravity=GRAVITY + rng.normal(0.0, HARD_GRAVITY_SPREAD),
        mode_hz=ARM_MODE_HZ * 5.0,
        damping=0.6,
        coulomb=COULOMB * 1.5,
        ripple=RIPPLE * 3.0,
        noise=JOINT_NOISE * 3.5,
        bias=0.1,
        drift=0.04,
    )


def offsets_drift_noise(rng: np.random.Generator, n: int, bias: np.ndarray,
                        drift: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """Per-recording offsets, a slow drift (a slope plus a random walk) and white noise."""
    c = len(bias)
    t = np.arange(n)[:, None] / FS
    walk = np.cumsum(rng.standard_normal((n, c)), axis=0) * (0.3 * drift / np.sqrt(FS))
    white = rng.standard_normal((n, c)) * (noise * rng.uniform(0.8, 1.2, c))
    return rng.normal(0.0, bias) + rng.normal(0.0, drift) * t + walk + white


def ft_reading(contact: Contact, rng: np.random.Generator, noise: np.ndarray = FT_NOISE,
               drift: np.ndarray = FT_DRIFT) -> np.ndarray:
    """The 6 channels (Fx, Fy, Fz in N; Tx, Ty, Tz in N·m) of the sensor beneath the fixture.

    The torques are those of the contact force about the sensor origin, T = M + r × F, with
    r the contact point relative to the sensor (the box top ``BOX_HEIGHT`` above it, the box
    placed within a few mm of the sensor axis). Each component passes through its fixture
    mode, so the sudden release rings down over ~0.1 s. ``noise`` (white, per sample) and
    ``drift`` (slope std per second) per channel.
    """
    box = np.array([rng.normal(0.0, 2e-3), rng.normal(0.0, 2e-3), -BOX_HEIGHT])
    r = contact.point + box
    torque = contact.moment + np.cross(r, contact.force)
    wrench = np.column_stack([contact.force, torque])
    freqs = FT_MODE_HZ * rng.uniform(0.96, 1.04, 6)
    damping = FT_DAMPING * rng.uniform(0.9, 1.1, 6)
    measured = np.column_stack(
        [oscillator(wrench[:, c], freqs[c], damping[c]) for c in range(6)]
    )
    y = sample(measured)
    out = y + offsets_drift_noise(rng, len(y), FT_BIAS, drift, noise)
    out[:, 4] += GRAVITY_TORQUE * uniform(rng, 0.6, 1.4)
    return out


def _rotation(axis: str, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    if axis == "z":
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def jacobian(q: np.ndarray) -> np.ndarray:
    """Geometric Jacobian (6 × 7, base frame) of the arm at the tool centre point in pose ``q``.

    Column i is (zᵢ × (p_tcp − pᵢ), zᵢ) for revolute joint i at pᵢ with axis zᵢ, so that
    Jᵀ maps the wrench the tool applies (force; moment about the TCP) to joint torques.
    """
    rot, p = np.eye(3), np.zeros(3)
    positions, axes = [], []
    for axis, link, angle in zip(ARM_AXES, ARM_LINKS, q, strict=True):
        p = p + rot[:, 2] * link
        positions.append(p)
        axes.append(rot[:, 2] if axis == "z" else rot[:, 1])
        rot = rot @ _rotation(axis, angle)
    tcp = p + rot[:, 2] * ARM_TOOL
    z, positions = np.array(axes), np.array(positions)
    return np.vstack([np.cross(z, tcp - positions).T, z.T])


def perturbed_jacobian(rng: np.random.Generator, pose: np.ndarray = ARM_POSE) -> np.ndarray:
    """The Jacobian in this recording's pose: ``pose`` within ~1° per joint."""
    return jacobian(pose + rng.normal(0.0, POSE_SPREAD, 7))


def joint_reading(contact: Contact, rng: np.random.Generator, arm: Arm | None = None
                  ) -> np.ndarray:
    """The 7 joint torques (N·m) while the tool applies the contact wrench (K).

    τ = g(q) + H·(Jᵀ·w + τ_f): the wrench w the robot applies at the tool centre point (the
    contact force and its moment about the TCP, in the base frame) mapped by the transposed
    Jacobian, plus the joint friction τ_f, as delivered by the servo through the arm's own
    modes H (a damped oscillator per joint); g the gravity load (per recording,
    slowly changing with the travel); τ_f joint friction, Coulomb (smoothed sign) + viscous
    on the joint velocities q̇ = J⁺·v, with low-frequency fluctuations (lubrication, load),
    largest on the joints that barely move and sit in their stiction band; harmonic-drive
    ripple periodic in the joint angle; white noise. The friction makes these channels much
    noisier than the force/torque sensor (K). ``arm``: posture and servo (default: K's).
    """
    arm = Arm() if arm is None else arm
    jac = perturbed_jacobian(rng, arm.pose)
    force = contact.force @ FEATURE_TO_BASE.T
    about_tcp = contact.moment + np.cross(contact.lever_tool, contact.force)
    wrench = np.column_stack([force, about_tcp @ FEATURE_TO_BASE.T])
    load = wrench @ jac  # (n, 7): Jᵀ·w for every fine point

    n = len(load)
    twist = np.column_stack([contact.velocity @ FEATURE_TO_BASE.T, np.zeros((n, 3))])
    qdot = twist @ np.linalg.pinv(jac).T
    angle = np.cumsum(qdot, axis=0) * (1.0 / (FS * OVERSAMPLE))
    coulomb = arm.coulomb * rng.uniform(0.8, 1.2, 7)
    sliding = np.tanh(qdot / STRIBECK_VELOCITY)
    spread = coulomb * (FRICTION_NOISE[0] + FRICTION_NOISE[1] * (1 - np.abs(sliding)))
    fluctuation = coloured_noise(rng, n, 1.0, FRICTION_NOISE_HZ, channels=7) * spread
    friction = coulomb * sliding + VISCOUS * qdot + fluctuation
    phase = rng.uniform(0, 2 * np.pi, (2, 7))
    ripple = arm.ripple * (np.sin(2 * GEAR * angle + phase[0]) + 0.5 * np.sin(
        4 * GEAR * angle + phase[1]))
    # the servo delivers load + friction + ripple through the arm's own modes
    freqs = arm.mode_hz * rng.uniform(0.95, 1.05, 7)
    damping = arm.damping * rng.uniform(0.9, 1.1, 7)
    internal = load + friction + ripple
    tau = np.column_stack([oscillator(internal[:, j], freqs[j], damping[j]) for j in range(7)])
    gravity = arm.gravity + rng.normal(0.0, 0.15, 7) + np.outer(contact.travel,
                                                             rng.normal(0.0, 20.0, 7))
    y = sample(tau + gravity)
    return y + offsets_drift_noise(
        rng, len(y), np.full(7, arm.bias), np.full(7, arm.drift), arm.noise
    )
