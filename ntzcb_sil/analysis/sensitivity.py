"""Input sensitivity estimated from an excited run, and its linear prediction (pure).

Measurement (ISO 14839-3): the controller sums a test signal ``e`` with one axis's measured displacement,
``v = y + e`` is what its law sees (:mod:`ntzcb_sim_node.core.excitation`); the input sensitivity is
``Gs(jw) = V / E``. With a stepped sine each step's window holds exactly ``p`` periods of ``n`` samples, so the
single DFT bin

    X = (2/n) sum_{j<n} x[w + j] exp(-2 pi i p j / n)        (w the window's first sample)

is the least-squares phasor of the tone with no leakage from it, and ``Gs = V / E``. What does not come from
the excitation (the 1X unbalance response, runout, noise of a fixed seed, the start-up transient) is removed
exactly by subtracting the same bin of a *baseline* run of the same configuration without excitation: the
bench is deterministic, so ``Gs = (V - V0) / E = 1 + (Y - Y0) / E``. :func:`stepped_sine_estimate` also
returns the distortion of each window: the rms of ``(y - y0)`` left after removing its fitted tone, relative to
the rms of the excitation (transient not settled, saturation or contacts: 0 for a settled linear loop).

For a broadband record (multisine, chirp) :func:`h1_estimate` is the H1 estimator ``S_ev / S_ee`` (Welch).

The ISO 14839 zones and the clearances are in :mod:`ntzcb_sil.analysis.zones`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.optimize as so
import scipy.signal as ss

from amb_controller_node.core.closed_loop import Law, input_sensitivity
from ntzcb_sim_node.core.excitation import Step
from ntzcb_sim_node.core.params import PlantParams
from ntzcb_sim_node.core.state import Support

CHANNELS = ("xb", "yb", "xs", "ys")

def single_bin(x: np.ndarray, start: int, n: int, cycles: int) -> complex:
    """Phasor ``X`` of ``x[start:start+n] ~ Re(X exp(2 pi i cycles j / n))`` (one DFT bin, 2/n scaled)."""
    seg = np.asarray(x[start : start + n], dtype=float)
    if len(seg) != n:
        raise ValueError(f"window [{start}, {start + n}) is beyond the record ({len(x)} samples)")
    j = np.arange(n)
    return complex(2.0 / n * np.sum(seg * np.exp(-2j * math.pi * cycles * j / n)))


@dataclass(frozen=True)
class Estimate:
    """Stepped-sine estimate of one axis: per step its frequency, ``Gs`` and distortion."""

    frequency_hz: np.ndarray  # (m,)
    gs: np.ndarray  # (m,) complex
    distortion: np.ndarray  # (m,) rms of what the tone does not explain / rms of the excitation


def stepped_sine_estimate(steps: Sequence[Step], y: np.ndarray, e: np.ndarray,
                          y0: np.ndarray | None = None) -> Estimate:
    """``Gs = 1 + (Y - Y0) / E`` per step from the excited channel's reading ``y``, the excitation ``e`` and the
    baseline reading ``y0`` (same samples, no excitation; None: taken as 0)."""
    f, gs, dist = [], [], []
    for s in steps:
        d = np.asarray(y[s.window : s.end], dtype=float)
        if y0 is not None:
            d = d - np.asarray(y0[s.window : s.end], dtype=float)
        ee = single_bin(e, s.window, s.n, s.cycles)
        dd = single_bin(d, 0, s.n, s.cycles)
        j = np.arange(s.n)
        tone = np.real(dd * np.exp(2j * math.pi * s.cycles * j / s.n))
        rest = d - tone
        f.append(s.frequency_hz)
        gs.append(1.0 + dd / ee)
        dist.append(float(np.sqrt(np.mean(rest**2)) / max(abs(ee) / math.sqrt(2.0), 1e-300)))
    return Estimate(np.array(f), np.array(gs, dtype=complex), np.array(dist))


def h1_estimate(e: np.ndarray, v: np.ndarray, rate_hz: float, nperseg: int = 4096) -> tuple[np.ndarray, np.ndarray]:
    """H1 estimate ``S_ev / S_ee`` of ``v / e`` (Welch, Hann, half overlap): frequencies [Hz] and H (complex)."""
    f, see = ss.welch(e, fs=rate_hz, nperseg=nperseg)
    _, sev = ss.csd(e, v, fs=rate_hz, nperseg=nperseg)
    with np.errstate(divide="ignore", invalid="ignore"):
        return f, sev / see


def predicted(plant: PlantParams, support: Support, pid: Law, freqs_hz: np.ndarray, delay_samples: int,
              speed_rpm: float, channel: int) -> np.ndarray:
    """The linear prediction ``Gs_ii`` (complex) of ``channel`` at ``freqs_hz`` (closed_loop.input_sensitivity)."""
    return input_sensitivity(plant, support, pid, freqs_hz, delay_samples, speed_rpm)[:, channel, channel]


def predicted_peak(plant: PlantParams, support: Support, pid: Law, delay_samples: int, speed_rpm: float,
                   channel: int, f_lo: float, f_hi: float) -> tuple[float, float]:
    """Maximum of the predicted ``|Gs_ii|`` over ``[f_lo, f_hi]`` Hz and its frequency: a dense log grid, then a
    bounded scalar search between the grid neighbours of the largest value (to 1e-6 Hz)."""
    grid = np.geomspace(f_lo, f_hi, 4000)
    mag = np.abs(predicted(plant, support, pid, grid, delay_samples, speed_rpm, channel))
    j = int(np.argmax(mag))
    lo, hi = grid[max(j - 1, 0)], grid[min(j + 1, len(grid) - 1)]

    def neg(f: float) -> float:
        return -float(np.abs(predicted(plant, support, pid, np.array([f]), delay_samples, speed_rpm, channel)[0]))

    res = so.minimize_scalar(neg, bounds=(lo, hi), method="bounded", options={"xatol": 1e-6})
    if -float(res.fun) >= mag[j]:
        return -float(res.fun), float(res.x)
    return float(mag[j]), float(grid[j])


def half_power_width(plant: PlantParams, support: Support, pid: Law, delay_samples: int, speed_rpm: float,
                     channel: int, f_peak: float, peak: float) -> float:
    """Width [Hz] between the frequencies either side of ``f_peak`` where the predicted ``|Gs_ii|`` falls to
    ``peak / sqrt 2`` (searched within a factor 1.5 either side; that span where it does not fall so far)."""
    grid = np.geomspace(f_peak / 1.5, f_peak * 1.5, 20001)
    mag = np.abs(predicted(plant, support, pid, grid, delay_samples, speed_rpm, channel))
    below = mag < peak / math.sqrt(2.0)
    c = int(np.argmin(np.abs(grid - f_peak)))
    left = np.nonzero(below[:c])[0]
    right = np.nonzero(below[c:])[0]
    lo = float(grid[left[-1]]) if len(left) else float(grid[0])
    hi = float(grid[c + right[0]]) if len(right) else float(grid[-1])
    return hi - lo
