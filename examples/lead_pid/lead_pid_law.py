"""The example controller's law: a PID followed by a discrete lead stage, per axis (pure: numpy and the
standard library only, no project import: the example is written against the contract alone).

Per axis, at the sample rate ``fs = 1/T`` [Hz], on its input ``v`` [m] (the measured displacement, set point 0):

* PID (Tustin, as the paper's eq. 4 but with its own gains)::

      I[k] = I[k-1] + c (v[k] + v[k-1])                      c = ki T / 2
      D[k] = a D[k-1] + b (v[k] - v[k-1])                    a = (2 tau_d - T)/(2 tau_d + T), b = 2 kd/(2 tau_d + T)
      p[k] = kp v[k] + I[k] + D[k]                           [m]

* lead ``(1 + s/wz) / (1 + s/wp)`` (``wz = 2 pi lead_zero_hz < wp = 2 pi lead_pole_hz``), Tustin::

      q[k] = b0 p[k] + b1 p[k-1] - a1 q[k-1]                  [m]

* command ``i[k] = gain q[k] + offset`` [A], saturated at ``+-current_limit`` (the total), with conditional
  integration (anti-windup: while saturated, an increment of ``I`` pointing further into the saturation is
  not taken).

``gain`` [A/m] is the sensor and amplifier chain (the paper's 8000 V/m x 1.5 A/V = 12,000 A/m). The
``offset`` of each channel is its gravity feed-forward [A] (the bias current that holds the static state at
t = 0); the integrator removes whatever the offset misses. :meth:`AxisLaw.state_space` is the linear law
(unsaturated, no offset) with the same coefficients as :meth:`AxisLaw.update`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

AXES = ("xb", "yb", "xs", "ys")  # inputs; command channels xb, yb (left AMB), xa, ya (right AMB)


@dataclass(frozen=True)
class LawParams:
    """The gains of one axis law and its digital implementation (SI units)."""

    kp: float  # proportional gain [-]
    ki: float  # integral gain [1/s]
    kd: float  # derivative gain [s]
    tau_d: float  # derivative filter time constant [s]
    lead_zero_hz: float  # lead zero [Hz]
    lead_pole_hz: float  # lead pole [Hz] (> the zero: phase lead; Tustin maps any pole > 0 inside |z| < 1)
    rate_hz: float  # sample rate the law is designed for [Hz]
    gain: float = 12000.0  # sensor x amplifier gain [A/m]
    current_limit: float = 3.0  # saturation of the total command |i| [A]
    offsets: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0])  # per channel [A]

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} = {v!r}: must be a finite number >= 0")
        for name in ("tau_d", "lead_zero_hz", "lead_pole_hz", "rate_hz", "gain", "current_limit"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} = {v!r}: must be a finite number > 0")
        if len(self.offsets) != 4 or not all(math.isfinite(float(o)) for o in self.offsets):
            raise ValueError(f"offsets = {self.offsets!r}: must be 4 finite currents [A]")

    @staticmethod
    def from_dict(d: Mapping[str, object]) -> LawParams:
        known = {f for f in LawParams.__dataclass_fields__}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown law parameter(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        return LawParams(**d)  # type: ignore[arg-type]

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


class AxisLaw:
    """One axis: ``update(v) -> i`` [m -> A]; state ``[I, D, v_prev, p_prev, q_prev]``."""

    __slots__ = ("_a", "_a1", "_b", "_b0", "_b1", "_c", "_g", "_kp", "_lim", "offset", "params", "x")

    def __init__(self, params: LawParams, offset: float = 0.0) -> None:
        p = self.params = params
        t = 1.0 / p.rate_hz
        self._kp = float(p.kp)
        self._c = 0.5 * p.ki * t
        self._a = (2.0 * p.tau_d - t) / (2.0 * p.tau_d + t)
        self._b = 2.0 * p.kd / (2.0 * p.tau_d + t)
        # lead (1 + s/wz)/(1 + s/wp), s -> (2/T)(z - 1)/(z + 1): (tz z - tz + z + 1)... normalised by the pole
        kz = 2.0 / (t * 2.0 * math.pi * p.lead_zero_hz)
        kq = 2.0 / (t * 2.0 * math.pi * p.lead_pole_hz)
        self._b0 = (1.0 + kz) / (1.0 + kq)
        self._b1 = (1.0 - kz) / (1.0 + kq)
        self._a1 = (1.0 - kq) / (1.0 + kq)
        self._g = float(p.gain)
        self._lim = float(p.current_limit)
        self.offset = float(offset)
        self.x = [0.0, 0.0, 0.0, 0.0, 0.0]

    def reset(self) -> None:
        self.x = [0.0, 0.0, 0.0, 0.0, 0.0]

    def update(self, v: float) -> float:
        """One sample: input ``v`` [m] -> command [A] (saturated, with offset)."""
        i_old, d_old, vp, pp, qp = self.x
        d = self._a * d_old + self._b * (v - vp)
        di = self._c * (v + vp)
        i_new = i_old + di
        kpv = self._kp * v
        b0, b1, a1 = self._b0, self._b1, self._a1
        q = b0 * (kpv + i_new + d) + b1 * pp - a1 * qp
        out = self._g * q + self.offset
        lim = self._lim
        if (out > lim and di > 0.0) or (out < -lim and di < 0.0):  # conditional integration
            i_new = i_old
            q = b0 * (kpv + i_new + d) + b1 * pp - a1 * qp
            out = self._g * q + self.offset
        self.x = [i_new, d, v, kpv + i_new + d, q]
        return lim if out > lim else -lim if out < -lim else out

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``x[k+1] = A x[k] + B v[k]``, ``i[k] = C x[k] + D v[k]`` [A/m] of the unsaturated law without offset,
        ``x = [I, D, v_prev, p_prev, q_prev]`` before the update of sample k (the coefficients of :meth:`update`)."""
        a, b, c, kp, g = self._a, self._b, self._c, self._kp, self._g
        b0, b1, a1 = self._b0, self._b1, self._a1
        # p[k] = kp v + (I + c(v + vp)) + (a D + b (v - vp)) = [1, a, c - b, 0, 0] x + (kp + c + b) v
        cp = np.array([1.0, a, c - b, 0.0, 0.0])
        dp = kp + c + b
        cq = b0 * cp + np.array([0.0, 0.0, 0.0, b1, -a1])
        dq = b0 * dp
        am = np.array([[1.0, 0.0, c, 0.0, 0.0], [0.0, a, -b, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0], cp, cq])
        bm = np.array([[c], [b], [1.0], [dp], [dq]])
        return am, bm, g * cq[None, :], np.array([[g * dq]])

    def frequency_response(self, f_hz: float) -> complex:
        """``i/v`` [A/m] at ``z = exp(j 2 pi f T)`` (unsaturated, no offset)."""
        am, bm, cm, dm = self.state_space()
        z = np.exp(2j * math.pi * f_hz / self.params.rate_hz)
        return complex((cm @ np.linalg.solve(z * np.eye(5) - am, bm) + dm)[0, 0])

    def designed_response(self, f_hz: float) -> complex:
        """The designed transfer function ``gain PID(s) lead(s)`` at ``s = (2/T) tanh(j pi f T)``: the Tustin
        image of the continuous design, which :meth:`frequency_response` must equal (a check of the code)."""
        p = self.params
        t = 1.0 / p.rate_hz
        s = 2.0 / t * (np.exp(2j * math.pi * f_hz * t) - 1.0) / (np.exp(2j * math.pi * f_hz * t) + 1.0)
        pid = p.kp + p.ki / s + p.kd * s / (1.0 + p.tau_d * s)
        lead = (1.0 + s / (2.0 * math.pi * p.lead_zero_hz)) / (1.0 + s / (2.0 * math.pi * p.lead_pole_hz))
        return complex(p.gain * pid * lead)


class LeadPidLaw:
    """The four channels: ``update([xb, yb, xs, ys]) -> [i_xb, i_yb, i_xa, i_ya]`` [A]."""

    def __init__(self, params: LawParams) -> None:
        self.params = params
        self.axes = tuple(AxisLaw(params, float(o)) for o in params.offsets)

    def update(self, v: Sequence[float]) -> list[float]:
        return [law.update(float(x)) for law, x in zip(self.axes, v, strict=True)]
