"""Shared building blocks of the simulator: time grids, motion profiles, pulses, oscillators.

Every model is integrated on a fine grid (``FS_FINE`` = 8 × 250 Hz) so that sub-sample
events (the latch release, a 2 ms kick) and the structural ring-down are represented
faithfully; the sensors then sample the fine signal every ``OVERSAMPLE``-th point, without
an anti-aliasing filter (the ATI sensor of S was used "without any configured low-pass
filter"). Units: m, s, N, N·m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

FS = 250.0  # Hz, output sample rate (S IV-A, K II-B)
OVERSAMPLE = 8
FS_FINE = FS * OVERSAMPLE
DT_FINE = 1.0 / FS_FINE


@dataclass(frozen=True)
class Contact:
    """What a motion model hands to the sensor models, on the fine grid (n points).

    Feature frame of S Sec. II: x, y horizontal, z pointing down into the box.

    ``force``: (n, 3) N, force the switch exerts on the box. ``moment``: (n, 3) N·m, the
    contact's own moment about ``point``. ``point``: (n, 3) m, contact point relative to the
    box reference (slot centre on the box top). ``lever_tool``: (n, 3) m, the contact point
    relative to the robot's tool centre point. ``velocity``: (n, 3) m/s, tool velocity.
    ``travel``: (n,) m, commanded travel along the motion (slow configuration change).
    ``event_time``: s, the instant the latch releases / the switch drops, from the model
    state. ``n_samples``: recording length at ``FS``.
    """

    force: np.ndarray
    moment: np.ndarray
    point: np.ndarray
    lever_tool: np.ndarray
    velocity: np.ndarray
    travel: np.ndarray
    event_time: float
    n_samples: int


def n_fine(n_samples: int) -> int:
    """Fine-grid points covering ``n_samples`` output samples (sample k is fine point 8k)."""
    return (n_samples - 1) * OVERSAMPLE + 1


def fine_time(n_samples: int) -> np.ndarray:
    """Time (s) of the fine grid of a recording of ``n_samples`` output samples."""
    return np.arange(n_fine(n_samples)) * DT_FINE


def sample(x: np.ndarray) -> np.ndarray:
    """The output samples (every ``OVERSAMPLE``-th fine point, no anti-aliasing filter)."""
    return x[::OVERSAMPLE]


def recording_length(event_time: float, stop_time: float, tail: float, after: float) -> int:
    """Samples up to ``tail`` s after the motion stopped and ≥ ``after`` s past the event."""
    end = max(stop_time + tail, event_time + after)
    return int(np.ceil(end * FS)) + 1


def ramp_travel(t: np.ndarray, speed: float, start: float, accel_time: float,
                stop: float = np.inf) -> np.ndarray:
    """Travel (m) of a guarded motion: still until ``start``, velocity ramping linearly to
    ``speed`` (m/s) over ``accel_time`` (s), then constant; held from ``stop`` on (the
    guarded motion ended; the position controller holds the pose)."""
    tau = np.clip(np.minimum(t, stop) - start, 0.0, None)
    return speed * np.where(tau < accel_time, tau**2 / (2 * accel_time), tau - accel_time / 2)


def ramp_velocity(t: np.ndarray, speed: float, start: float, accel_time: float,
                  stop: float = np.inf) -> np.ndarray:
    """Velocity (m/s) of :func:`ramp_travel`."""
    v = speed * np.clip((t - start) / accel_time, 0.0, 1.0)
    return np.where(t < stop, v, 0.0)


def ramp_time(distance: float, speed: float, start: float, accel_time: float) -> float:
    """The instant (s) :func:`ramp_travel` reaches ``distance`` (m); its inverse."""
    if distance <= 0:
        return start
    if distance < speed * accel_time / 2:
        return start + float(np.sqrt(2 * accel_time * distance / speed))
    return start + distance / speed + accel_time / 2


def smoothstep(t: np.ndarray, start: float, duration: float) -> np.ndarray:
    """0 before ``start``, 1 after ``start + duration``, a C¹ cubic in between."""
    u = np.clip((t - start) / duration, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def half_sine(t: np.ndarray, start: float, width: float) -> np.ndarray:
    """A unit half-sine pulse of ``width`` s from ``start``: the force of a short impact."""
    u = (t - start) / width
    return np.where((u >= 0) & (u <= 1), np.sin(np.pi * np.clip(u, 0, 1)), 0.0)


def loop_response(t: np.ndarray, start: float, freq_hz: float, damping: float,
                  initial_rate: float = 0.0) -> np.ndarray:
    """Unit response of an underdamped 2nd-order loop (a force controller) from ``start``,
    entered with the rate ``initial_rate`` (1/s): x(0) = 0, x'(0) = initial_rate, x(∞) = 1."""
    w = 2 * np.pi * freq_hz
    a = damping * w
    wd = w * np.sqrt(1 - damping**2)
    tau = np.clip(t - start, 0.0, None)
    x = 1 - np.exp(-a * tau) * (np.cos(wd * tau) + (a - initial_rate) / wd * np.sin(wd * tau))
    return np.where(t >= start, x, 0.0)


def oscillator(x: np.ndarray, freq_hz: float, damping: float) -> np.ndarray:
    """Response (unit static gain) of a damped mass–spring mode to the 1-D input ``x``.

    ω²/(s² + 2ζωs + ω²), discretised on the fine grid by the bilinear transform
    s = K·(z − 1)/(z + 1), K = 2·fs, pre-warped so that the digital resonance is at ω;
    started in equilibrium with the first input value.
    """
    k = 2 * FS_FINE
    w = k * np.tan(np.pi * freq_hz / FS_FINE)  # pre-warped ω
    a0 = k * k + 2 * damping * w * k + w * w
    b = np.array([1.0, 2.0, 1.0]) * (w * w / a0)
    a = np.array([1.0, (2 * w * w - 2 * k * k) / a0, (k * k - 2 * damping * w * k + w * w) / a0])
    return signal.lfilter(b, a, x, zi=signal.lfilter_zi(b, a) * x[0])[0]


def coloured_noise(rng: np.random.Generator, n: int, sigma: float, corner_hz: float,
                   channels: int | None = None) -> np.ndarray:
    """Gaussian noise of standard deviation ≈ ``sigma``, first-order low-passed at ``corner_hz``
    on the fine grid (controller ripple, servo jitter)."""
    shape = (n,) if channels is None else (n, channels)
    a = np.exp(-2 * np.pi * corner_hz * DT_FINE)
    white = rng.standard_normal(shape) * sigma * np.sqrt(1 - a * a)
    zi_shape = (1,) if channels is None else (1, channels)
    zi = np.zeros(zi_shape)
    zi[0] = white[0] / np.sqrt(1 - a * a) * a  # start in the stationary distribution
    return signal.lfilter([1.0], [1.0, -a], white, axis=0, zi=zi)[0]


def texture(position: np.ndarray, amplitudes: np.ndarray, wavelengths: np.ndarray,
            phases: np.ndarray) -> np.ndarray:
    """Relative friction texture along a surface: a sum of sinusoids in position (m)."""
    arg = 2 * np.pi * position[..., None] / wavelengths + phases
    return np.sin(arg) @ amplitudes


def stick_slip(position: np.ndarray, amplitude: float, wavelength: float,
               phase: float) -> np.ndarray:
    """Relative stick-slip sawtooth along a surface: friction builds up slowly over
    ``wavelength`` and is released at once (zero mean)."""
    u = position / wavelength + phase
    return amplitude * (u - np.floor(u) - 0.5)


def uniform(rng: np.random.Generator, low: float, high: float) -> float:
    """One uniform draw, as a Python float."""
    return float(rng.uniform(low, high))


def signed(rng: np.random.Generator, low: float, high: float, size: int | None = None):
    """Magnitude uniform in [low, high] with a random sign."""
    mag = rng.uniform(low, high, size)
    sign = np.where(rng.random(size) < 0.5, -1.0, 1.0)
    return mag * sign if size is not None else float(mag * sign)
