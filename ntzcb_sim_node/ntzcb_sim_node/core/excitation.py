"""Additive test excitation at the controller's sensor input (ISO 14839-3's injection point; pure, no ROS).

A test signal ``e[k]`` [m] is summed with the measured displacement of one axis before the control law: the
law sees ``v[k] = y[k] + e[k]``. Where it is summed is ``controller.excite_at``: ``controller`` (the default)
in our controller core, after its hold of invalid readings (:mod:`amb_controller_node.core.loop`); ``plant``
in the plant core, which publishes ``y[k] + e[k]`` on its axis after the sensor faults
(:class:`ntzcb_sim_node.core.loop.PlantLoop`), so that any controller, also one that knows nothing of the
excitation, sees ``v`` (the same double either way: ``y + e`` is rounded once, by whoever adds it). ``e[k]`` is
a pure function of the sample index ``k`` and the parameters ``controller.excite_*`` (:class:`ExcitationParams`),
so the ROS nodes and the batch path apply the same bits, and a bag's excitation is reconstructed from its
recorded configuration and the samples' ``seq`` (:meth:`Excitation.signal`); nothing else is recorded.
``controller.excite_axis = ''`` (the default) is off: no excitation object exists and the loop is unchanged.
The module lives with the plant (a pure signal generator) so that both cores can use it.

Signals (``controller.excite_signal``), each of amplitude ``A = controller.excite_amplitude`` [m], starting at
``k0 = ceil(controller.excite_start * rate)``:

* ``stepped_sine``: one sine per frequency of ``controller.excite_frequencies``, in order. Step ``i`` lasts a
  settling time (``controller.excite_settle``) and then a measurement window of ``n_i`` samples holding exactly
  ``p_i`` periods, so that a single DFT bin over the window has no leakage: the applied frequency is
  ``p_i rate / n_i`` with ``n_i = round(p_i rate / f_i)`` and ``p_i`` the number in ``[c, 2c]``,
  ``c = max(excite_cycles, ceil(f_i * excite_window))``, that brings it closest to the requested ``f_i``
  (:func:`window_of`; never further than ``0.5/n_i`` relative). Within the step
  ``e[k] = A sin(2 pi ((p_i (k - s_i)) mod n_i) / n_i)``, ``s_i`` its first sample; zero after the last step.
* ``multisine``: ``A sum_m sin(2 pi f_m (k - k0) T + phi_m)`` with Schroeder phases
  ``phi_m = -pi m (m - 1) / M`` (a low crest factor), for ``controller.excite_duration`` seconds (0: to the end).
* ``chirp``: a logarithmic sweep from ``f_0`` to ``f_1`` (the two frequencies) over ``excite_duration`` seconds,
  phase ``2 pi f_0 D (r^(t/D) - 1) / ln r``, ``r = f_1 / f_0``; zero afterwards.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

from ntzcb_sim_node.core.params import ParameterError, in_range, one_of

AXES = ("xb", "yb", "xs", "ys")  # the measurement channels, in the order of the controller's input
SIGNALS = ("stepped_sine", "multisine", "chirp")
SUMMING_POINTS = ("controller", "plant")  # controller.excite_at: who adds e to the reading


@dataclass(frozen=True)
class ExcitationParams:
    """``controller.excite_*``: the test signal summed with one axis's measurement (off when ``axis`` is '')."""

    excite_axis: str = ""  # '' (off) | xb | yb | xs | ys
    excite_signal: str = "stepped_sine"  # stepped_sine | multisine | chirp
    excite_amplitude: float = 1.0e-6  # amplitude of the sine, of each tone, of the sweep [m]
    excite_frequencies: list[float] = field(default_factory=list)  # [Hz]; chirp: [start, stop]
    excite_start: float = 0.0  # simulation time of the first excited sample [s]
    excite_settle: float = 0.05  # stepped sine: settling time of each step before its window [s]
    excite_cycles: int = 8  # stepped sine: least number of periods in each step's window
    excite_window: float = 0.01  # stepped sine: least length of each step's window [s]
    excite_duration: float = 0.0  # multisine: length (0 = to the end of the run); chirp: sweep time [s]
    excite_at: str = "controller"  # controller (our controller core adds e) | plant (the plant publishes y + e)

    def __post_init__(self) -> None:
        if self.excite_axis not in ("", *AXES):
            raise ParameterError("excite_axis", self.excite_axis, f"must be '' (off) or one of {', '.join(AXES)}")
        one_of("excite_signal", self.excite_signal, SIGNALS)
        a = self.excite_amplitude
        if isinstance(a, bool) or not isinstance(a, (int, float)) or not 0.0 < a <= 1.0e-3:
            raise ParameterError("excite_amplitude", a, "must be in (0, 1e-3] m")
        for f in self.excite_frequencies:
            if not f > 0.0:
                raise ParameterError("excite_frequencies", self.excite_frequencies, "must all be > 0 Hz")
        in_range("excite_start", self.excite_start, 0.0, 1.0e6)
        in_range("excite_settle", self.excite_settle, 0.0, 1.0e3)
        c = self.excite_cycles
        if isinstance(c, bool) or not isinstance(c, int) or not 1 <= c <= 10**6:
            raise ParameterError("excite_cycles", c, "must be an integer in [1, 1000000]")
        in_range("excite_window", self.excite_window, 0.0, 1.0e3)
        in_range("excite_duration", self.excite_duration, 0.0, 1.0e6)
        one_of("excite_at", self.excite_at, SUMMING_POINTS)
        if not self.excite_axis:
            return
        n = len(self.excite_frequencies)
        if self.excite_signal == "chirp":
            if n != 2:
                raise ParameterError("excite_frequencies", self.excite_frequencies,
                                     "must be [start, stop] (two frequencies) for a chirp")
            if not self.excite_duration > 0.0:
                raise ParameterError("excite_duration", self.excite_duration, "must be > 0 s for a chirp")
        elif n == 0:
            raise ParameterError("excite_frequencies", self.excite_frequencies,
                                 f"must list at least one frequency for a {self.excite_signal}")

    @property
    def active(self) -> bool:
        return bool(self.excite_axis)


def check_nyquist(p: ExcitationParams, rate_hz: float) -> str:
    """'' if every frequency of an active excitation is below the Nyquist frequency of ``rate_hz``, else why not."""
    if p.active and any(f >= 0.5 * rate_hz for f in p.excite_frequencies):
        return f"must all be below the Nyquist frequency controller.rate_hz / 2 = {0.5 * rate_hz:g} Hz"
    return ""


@dataclass(frozen=True)
class Step:
    """One step of a stepped sine: samples ``[start, window)`` settle, ``[window, end)`` are measured."""

    start: int
    window: int  # first sample of the measurement window
    n: int  # samples in the window
    cycles: int  # whole periods in the window
    frequency_hz: float  # applied: cycles * rate / n

    @property
    def end(self) -> int:
        return self.window + self.n


def window_of(f: float, rate_hz: float, cycles: int, window: float) -> tuple[int, int]:
    """``(p, n)``: ``p`` whole periods in ``n`` samples, ``p rate / n`` closest to ``f`` for ``p`` in ``[c, 2c]``,
    ``c = max(cycles, ceil(f window))`` (the smallest such ``p`` on a tie)."""
    c = max(cycles, math.ceil(f * window - 1e-9))
    best = (math.inf, c, 0)
    for p in range(c, 2 * c + 1):
        n = max(2 * p + 1, round(p * rate_hz / f))  # > 2 samples per period (below Nyquist)
        err = abs(p * rate_hz / n - f)
        if err < best[0]:
            best = (err, p, n)
    return best[1], best[2]


def stepped_sine_steps(p: ExcitationParams, rate_hz: float) -> list[Step]:
    """The steps of a stepped sine (see the module docstring), from ``excite_start`` on."""
    k = math.ceil(p.excite_start * rate_hz - 1e-9)
    settle = math.ceil(p.excite_settle * rate_hz - 1e-9)
    steps = []
    for f in p.excite_frequencies:
        cycles, n = window_of(f, rate_hz, p.excite_cycles, p.excite_window)
        steps.append(Step(k, k + settle, n, cycles, cycles * rate_hz / n))
        k += settle + n
    return steps


class Excitation:
    """The excitation of one axis: ``value(k)`` [m] is a pure function of the sample index ``k``."""

    def __init__(self, params: ExcitationParams, rate_hz: float) -> None:
        if not params.active:
            raise ValueError("the excitation is off (controller.excite_axis is '')")
        self.params = params
        self.rate_hz = float(rate_hz)
        self.channel = AXES.index(params.excite_axis)
        self.amplitude = float(params.excite_amplitude)
        self.k0 = math.ceil(params.excite_start * rate_hz - 1e-9)
        self.steps = stepped_sine_steps(params, rate_hz) if params.excite_signal == "stepped_sine" else []
        self._starts = [s.start for s in self.steps]
        freqs = [float(f) for f in params.excite_frequencies]
        m = len(freqs)
        self._tones = [(f / self.rate_hz, -math.pi * j * (j - 1) / m) for j, f in enumerate(freqs, start=1)]
        dur = round(params.excite_duration * rate_hz)
        if params.excite_signal == "stepped_sine":
            self.end = self.steps[-1].end if self.steps else self.k0
        else:
            self.end = self.k0 + dur if dur > 0 else -1  # -1: to the end of the run
        if params.excite_signal == "chirp":
            f0, f1 = freqs
            self._chirp_d = params.excite_duration
            self._chirp_r = math.log(f1 / f0)
            self._chirp_f0 = f0
        self.value = {"stepped_sine": self._stepped, "multisine": self._multisine, "chirp": self._chirp}[
            params.excite_signal]

    def active_at(self, k: int) -> bool:
        return k >= self.k0 and (self.end < 0 or k < self.end)

    def _stepped(self, k: int) -> float:
        i = bisect.bisect_right(self._starts, k) - 1
        if i < 0:
            return 0.0
        s = self.steps[i]
        if k >= s.end:
            return 0.0
        return self.amplitude * math.sin(2.0 * math.pi * ((s.cycles * (k - s.start)) % s.n) / s.n)

    def _multisine(self, k: int) -> float:
        if not self.active_at(k):
            return 0.0
        j = k - self.k0
        return self.amplitude * sum(math.sin(2.0 * math.pi * math.fmod(fr * j, 1.0) + ph) for fr, ph in self._tones)

    def _chirp(self, k: int) -> float:
        if not self.active_at(k):
            return 0.0
        t = (k - self.k0) / self.rate_hz
        d, r, f0 = self._chirp_d, self._chirp_r, self._chirp_f0
        cycles = f0 * t if abs(r) < 1e-12 else f0 * d * math.expm1(r * t / d) / r
        return self.amplitude * math.sin(2.0 * math.pi * math.fmod(cycles, 1.0))

    def signal(self, seq: range | list[int]) -> list[float]:
        """``value(k)`` for every ``k`` of ``seq`` (e.g. the ``seq`` of a bag's sensor samples)."""
        v = self.value
        return [v(int(k)) for k in seq]

    def describe(self) -> str:
        p = self.params
        what = (f"{len(self.steps)} steps {self.steps[0].frequency_hz:g}-{self.steps[-1].frequency_hz:g} Hz"
                if self.steps else f"{p.excite_signal} {', '.join(f'{f:g}' for f in p.excite_frequencies)} Hz")
        return f"excitation on {p.excite_axis}: {what}, amplitude {p.excite_amplitude:g} m from sample {self.k0}"


def make_excitation(params: ExcitationParams, rate_hz: float, at: str | None = None) -> Excitation | None:
    """The excitation of ``params``, or None when it is off (or, with ``at``, summed elsewhere than ``at``)."""
    if not params.active or (at is not None and params.excite_at != at):
        return None
    return Excitation(params, rate_hz)
