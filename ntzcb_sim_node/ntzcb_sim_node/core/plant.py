"""PlantSim: the nonlinear plant stepped one control period at a time (wrapped by the ROS plant node and the
batch loop). Pure core: numpy + the numba kernel, no ROS.

Timing: step k covers ``[t_k, t_k+1)``, ``t_k = t_0 + k dt``, ``dt = 1/rate_hz``. ``sense()`` reads the sensors
at ``t_k``; ``advance(u)`` integrates the period with the zero-order-held current ``u`` (after the delay
buffer of ``delay_samples``) and increments ``k``.

Ownership: ``PlantSim.state`` returns a *copy*; the internal state only changes through ``advance`` and
``set_state``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ntzcb_sim_node.core import kernel as K
from ntzcb_sim_node.core.params import ParameterError, PlantParams
from ntzcb_sim_node.core.sensors import EddyCurrentSensors
from ntzcb_sim_node.core.state import N_COMMAND, N_STATE, Support
from ntzcb_sim_node.core.statics import bias_currents, static_state

EVENT_SUBSTEPS = 32  # default factor of the event substeps (sim.event_substeps): n_event = 32 n_sub
pack_params = K.pack_params


def step(state: np.ndarray, u: np.ndarray, dt: float, support_mask: int, p: np.ndarray, n_sub: int,
         n_event: int | None = None) -> np.ndarray:
    """The pure stepping function (:func:`.kernel.step`): the new state after one period, ``state`` unchanged;
    ``n_event`` defaults to ``EVENT_SUBSTEPS * n_sub``, as in :class:`PlantSim`."""
    return K.step(state, u, dt, support_mask, p, n_sub, EVENT_SUBSTEPS * n_sub if n_event is None else n_event)

ABSURD_COMMAND = K.ADV_ABSURD_COMMAND  # PlantSim.advance warning bits
PENETRATION = K.ADV_PENETRATION
SUBSTEP_OMEGA_H = 0.4  # automatic substeps: largest |λ| * h <= this (RK4; halving h then changes yb < 0.1 %)
_SHAPE = (N_COMMAND,)
_LEVITATED = Support.levitated()


class DivergenceError(RuntimeError):
    """The integrated state became non-finite (NaN/inf). The plant keeps the last finite state."""


@dataclass(frozen=True)
class PlantOutputs:
    """Forces and displacements at ``t_k`` (state at t_k, AMB currents = the last applied ZOH command).

    ``contact_fx``/``contact_fy`` (4,) [N]: x/y force magnitudes of edges 1..4 (>= 0; MSP1's edges push the
    journal to +x, MSP2's to -x, lower edges 2 and 4 push up; "paper": fx includes the x reaction cot α fy of a
    y law while its MSP is retracted). ``pen_x``/``pen_y`` (4,) [m]: penetrations of the x and y laws
    (negative = open; "paper": ``±yb + cot α min(ξ, 0)``; "paper_strict": ±yb even while gated off; "angled":
    both the normal penetration), see :mod:`.contacts`. ``magnet_force`` (2,) [N]: Fm mag² on MSP1, MSP2.
    ``amb_force`` (4,) [N]: AMB forces on the rotor ``[Fxb, Fyb, Fxa, Fya]`` (0 for a disabled AMB).
    ``fxb``, ``fyb`` [N]: contact resultant on the journal at b. ``xa``, ``ya`` [m]: displacement at the AMB a.
    """

    t: float
    contact_fx: np.ndarray
    contact_fy: np.ndarray
    pen_x: np.ndarray
    pen_y: np.ndarray
    magnet_force: np.ndarray
    amb_force: np.ndarray
    fxb: float
    fyb: float
    xa: float
    ya: float


@dataclass(frozen=True)
class ContactSample:
    """The catcher's contacts at t_k (``PlantSim.contact_sample``; what ``/plant/contacts`` carries).

    One entry per contact point: the four NTZCB edges, or the one journal-race contact of the conventional
    bearing. ``normal`` [N]: force of each contact on the journal (NTZCB: |(fx, fy)| of the edge); ``peak``
    [N]: its largest value over the period [t_k-1, t_k] (every substep of an event period); ``friction`` [N]:
    friction force on the journal along t = ẑ × n (counter-clockwise; NTZCB: 0, frictionless edges, A5a);
    ``msp_position``/``msp_velocity`` [m, m/s]: xp1, xp2 and their rates (empty for the conventional
    bearing); ``race_speed`` [rad/s]: the conventional bearing's inner race (0 for the NTZCB); ``energy`` [J]:
    energy dissipated in the contacts since the start of the run (contact damping and friction)."""

    normal: np.ndarray
    peak: np.ndarray
    friction: np.ndarray
    msp_position: np.ndarray
    msp_velocity: np.ndarray
    race_speed: float
    energy: float


def support_mask(support: Support, spin_down: bool = False) -> int:
    """Kernel bit mask: 1 left AMB, 2 right AMB, 4 magnet, 8 spin-down active."""
    return support.as_int() | (K.MASK_SPIN_DOWN if spin_down else 0)


def jacobian(p: np.ndarray, x: np.ndarray, u: np.ndarray, mask: int) -> np.ndarray:
    """Central-difference Jacobian (12x12) of the mechanical states (q, q̇, xp, vp) at ``x`` [SI]."""
    n = 12
    jac = np.zeros((n, n))
    f1 = np.zeros(N_STATE)
    f2 = np.zeros(N_STATE)
    us = np.zeros(N_COMMAND)
    K.saturate(np.asarray(u, dtype=float), p, us)
    for j in range(n):
        h = 1e-12 if j in (0, 1, 2, 3, 8, 9) else 1e-9
        xp = x.copy()
        xm = x.copy()
        xp[j] += h
        xm[j] -= h
        K.rhs(xp, us, mask, p, f1)
        K.rhs(xm, us, mask, p, f2)
        jac[:, j] = (f1[:n] - f2[:n]) / (2.0 * h)
    return jac


def stiffest_rate(params: PlantParams) -> float:
    """Largest |eigenvalue| [rad/s] of the linearised plant, taken at the engaged NTZCB statics.

    The engaged state carries the contact modes (the stiffest ones, ~1e4-1e5 rad/s); it is used whatever the
    current support, because the catcher may engage at any time. If no engaged equilibrium exists, a bound
    from the edge stiffness at 1 µm penetration is used: ω² = (2/mp + 6 (1/mr + Lb²/J)) k(1 µm).
    """
    p = pack_params(params)
    if params.conventional:
        return _conventional_rate(params, p)
    try:
        x = static_state(params, Support.ntzcb())
        u = bias_currents(params, Support.ntzcb())
        lam = np.linalg.eigvals(jacobian(p, x, u, Support.ntzcb().as_int()))
        w = float(np.max(np.abs(lam)))
    except ValueError:
        w = 0.0
    if not math.isfinite(w) or w <= 0.0:
        r, n = params.rotor, params.ntzcb
        k1 = (10.0 / 9.0) * n.kc * 1e-6 ** (1.0 / 9.0)
        w = math.sqrt(k1 * (2.0 / n.msp_mass + 6.0 * (1.0 / r.mass + r.lb**2 / r.inertia_transverse)))
    return w


def _conventional_rate(params: PlantParams, p: np.ndarray) -> float:
    """Conventional catcher: the larger of the Jacobian's largest |eigenvalue| with the journal resting on the
    race, and the slope of the regularised friction at the force of a 5 µm penetration (about 1.7 kN), which
    acts on the race's spin, the journal and the bearing: ``μ F (Rr²/Jr + 1/m_b + 1/m_j) / v0``."""
    x = static_state(params, Support.ntzcb())
    u = bias_currents(params, Support.ntzcb())
    w = float(np.max(np.abs(np.linalg.eigvals(jacobian(p, x, u, Support.ntzcb().as_int())))))
    r, cb = params.rotor, params.conventional_cb
    f_ref = cb.contact_stiffness * 5e-6 ** cb.contact_exponent
    rr = cb.journal_radius + cb.clearance
    m_j = 1.0 / (1.0 / r.mass + r.lb**2 / r.inertia_transverse)
    lam = cb.friction * f_ref * (rr**2 / cb.race_inertia + 1.0 / cb.bearing_mass + 1.0 / m_j) / cb.friction_speed
    return max(w, lam)


def auto_substeps(params: PlantParams, dt: float) -> int:
    """Substep rule: ``n = max(1, ceil(ω_max dt / 0.4))`` with ω_max = :func:`stiffest_rate` (RK4, ω h <= 0.4)."""
    return max(1, math.ceil(stiffest_rate(params) * dt / SUBSTEP_OMEGA_H))


class PlantSim:
    """Nonlinear plant of the AMB rotor with the NTZCB, one control period per :meth:`advance`.

    ``params``: physical parameters; ``rate_hz``: control rate [Hz]; ``support``: initial supports;
    ``delay_samples`` d: the command applied over [t_k, t_k+1) is the one passed to ``advance`` d calls earlier
    (the buffer starts filled with ``bias_currents(params, support)``, zeros if that support has no statics);
    ``substeps``: RK4 substeps per period (None: :func:`auto_substeps`); ``event_substeps``: their factor in a
    period in which a contact opens or closes (``n_event = event_substeps * n_sub``, kernel.integrate_period;
    1: fixed substeps); ``state``: initial state (None:
    ``static_state(params, support)``); ``spin_down``: apply ``rotor.spin_down_rate`` from the start (the
    attribute ``spin_down`` may be set at any time).
    """

    def __init__(self, params: PlantParams, rate_hz: float = 20000.0, support: Support = _LEVITATED,
                 delay_samples: int = 0, substeps: int | None = None, state: np.ndarray | None = None,
                 *, spin_down: bool = False, event_substeps: int = EVENT_SUBSTEPS) -> None:
        if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float)) or not math.isfinite(rate_hz) \
                or rate_hz <= 0.0:
            raise ParameterError("plant.rate_hz", rate_hz, "must be finite and > 0")
        if isinstance(delay_samples, bool) or not isinstance(delay_samples, int) or delay_samples < 0:
            raise ParameterError("plant.delay_samples", delay_samples, "must be an integer >= 0")
        if substeps is not None and (isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1):
            raise ParameterError("plant.substeps", substeps, "must be an integer >= 1 or None")
        if isinstance(event_substeps, bool) or not isinstance(event_substeps, int) or event_substeps < 1:
            raise ParameterError("plant.event_substeps", event_substeps, "must be an integer >= 1")
        self.params = params
        self.rate_hz = float(rate_hz)
        self.dt = 1.0 / self.rate_hz
        self.delay_samples = delay_samples
        self._p = pack_params(params)
        self.n_sub = auto_substeps(params, self.dt) if substeps is None else substeps
        self._support = support
        self._spin_down = bool(spin_down)
        self._iw = np.zeros(K.N_IW, dtype=np.int64)
        self._iw[K.IW_MASK] = support_mask(support, self._spin_down)
        self._iw[K.IW_NSUB] = self.n_sub
        self.n_event = self.n_sub * event_substeps
        self._iw[K.IW_NEVENT] = self.n_event
        x0 = static_state(params, support) if state is None else self._checked_state(state)
        try:
            u0 = bias_currents(params, support)
        except ValueError:
            u0 = np.zeros(N_COMMAND)
        us = np.zeros(N_COMMAND)
        K.saturate(u0, self._p, us)
        self._ws = K.new_workspace(x0, u0, delay_samples, self.dt)
        self._ws[K.WS_CMD, :4] = us
        self._x = self._ws[K.WS_X]  # view: the state row of the workspace
        self._cmd = self._ws[K.WS_CMD, :4]  # view: the applied command
        self._normals = np.zeros(4)
        self._normals_k = -2  # the sample whose contact forces _normals holds
        self._sensors = EddyCurrentSensors(params.sensor, self._p)
        self._out = np.zeros(K.N_OUT)

    # ---- properties ------------------------------------------------------------------------------------
    @property
    def k(self) -> int:
        """Step index: the state is at t_k."""
        return int(self._iw[K.IW_K])

    @property
    def t(self) -> float:
        """Simulation time of the state [s] (state entry TIME)."""
        return float(self._x[-1])

    @property
    def state(self) -> np.ndarray:
        """Copy of the current state vector (layout in :mod:`.state`)."""
        return self._x.copy()

    @property
    def packed_params(self) -> np.ndarray:
        """Copy of the packed parameter array used by the kernel."""
        return self._p.copy()

    @property
    def support(self) -> Support:
        return self._support

    @property
    def spin_down(self) -> bool:
        """Whether the constant deceleration ``rotor.spin_down_rate`` is being applied (Ω never below 0)."""
        return self._spin_down

    @spin_down.setter
    def spin_down(self, active: bool) -> None:
        self._spin_down = bool(active)
        self._iw[K.IW_MASK] = support_mask(self._support, self._spin_down)

    @property
    def applied_command(self) -> np.ndarray:
        """Saturated currents [A] applied over the last period (the initial buffer value before any advance)."""
        return self._cmd.copy()

    # ---- stepping --------------------------------------------------------------------------------------
    def set_support(self, support: Support) -> None:
        """Switch the supports at the current instant; the state is continuous (the coil current lags)."""
        self._support = support
        self._iw[K.IW_MASK] = support_mask(support, self._spin_down)

    @staticmethod
    def _checked_state(state: np.ndarray) -> np.ndarray:
        x = np.array(state, dtype=np.float64)
        if x.shape != (N_STATE,) or not np.all(np.isfinite(x)):
            raise ValueError(f"state must be a finite array of shape ({N_STATE},)")
        return x

    def set_state(self, state: np.ndarray) -> None:
        """Replace the state (shape (N_STATE,), finite); ``k`` and the delay buffer are kept."""
        self._x[:] = self._checked_state(state)
        self._ws[K.WS_PEAK, 6] = 0.0  # the contact power of the old state is stale
        self._sensors.invalidate()

    def advance(self, u: np.ndarray | Sequence[float]) -> int:
        """Integrate [t_k, t_k+1) with the ZOH command ``u = [i_xb, i_yb, i_xa, i_ya]`` [A]; k += 1.

        Raises ``ValueError`` (nothing changed) for a wrong shape or a non-finite entry, and
        :class:`DivergenceError` (state and k unchanged) if the integration produced a non-finite state.
        Returns the step's warnings: 0, or the bits ``ABSURD_COMMAND`` (an entry beyond
        ``ABSURD_CURRENT_FACTOR`` x ``amb.current_limit``; applied saturated like any current) and
        ``PENETRATION`` (a contact of the new state penetrates more than ``ntzcb.max_penetration``).
        """
        ua = u if type(u) is np.ndarray and u.dtype == np.float64 else np.asarray(u, dtype=np.float64)
        if ua.shape != _SHAPE:
            raise ValueError(f"command must have shape {_SHAPE}, got {ua.shape}")
        code = K.advance_kernel(self._ws, ua, self._iw, self._p)
        if code:
            if code == 1:
                raise ValueError(f"command must be finite, got {ua.tolist()!r}")
            if code == K.ADV_DIVERGED:
                raise DivergenceError(f"plant state became non-finite during step k={self.k} (t={self.t:.6f} s); "
                                      f"last finite state kept")
        return code

    def sense(self) -> np.ndarray:
        """Sensor readings ``[xb, yb, xs, ys]`` [m] at t_k (see :mod:`.sensors`)."""
        return self._sensors.read(self._x, int(self._iw[K.IW_K]))

    def true_measurement(self) -> np.ndarray:
        """Ideal displacements ``[xb, yb, xs, ys]`` [m] at the stations b and s."""
        y = np.empty(4)
        K.measure(self._x, self._p, y)
        return y

    def station_radii(self) -> tuple[float, float]:
        """Radial displacement of the rotor axis at the AMB a and at the catcher end b [m] (cheap: per step)."""
        xc, yc, thx, thy = self._x[:4].tolist()
        la, lb = self.params.rotor.la, self.params.rotor.lb
        return math.hypot(xc + la * thy, yc - la * thx), math.hypot(xc - lb * thy, yc + lb * thx)

    def max_penetration(self) -> float:
        """Largest penetration [m] of the contact laws that can carry force now (< 0: every contact open)."""
        return float(K.max_penetration(self._x, self._p))

    @property
    def substeps_used(self) -> int:
        """RK4 substeps of the last period: ``n_sub``, or ``n_event`` if a contact opened or closed in it."""
        return int(self._iw[K.IW_USED])

    def contact_forces(self) -> tuple[np.ndarray, np.ndarray]:
        """Force of each contact on the journal [N] at t_k (NTZCB edges 1..4: |(fx, fy)|) and its largest value
        over the last period [t_k-1, t_k]: over every substep of an event period (the integrator's own
        resolution), else the larger of the two ends (when the forces at t_k-1 were asked for too)."""
        k = self.k
        now = np.zeros(4)
        K.contact_normals(self._x, self._p, now)
        if self.substeps_used > self.n_sub:
            peak = np.maximum(self._ws[K.WS_PEAK, :4], now)
        elif self._normals_k == k - 1:
            peak = np.maximum(self._normals, now)
        else:
            peak = now.copy()
        self._normals, self._normals_k = now, k
        return now.copy(), peak

    @property
    def contact_energy(self) -> float:
        """Energy dissipated in the catcher's contacts since the start [J] (contact damping and friction)."""
        return float(self._ws[K.WS_PEAK, 4])

    def contact_sample(self) -> ContactSample:
        """The catcher's contacts at t_k (:class:`ContactSample`); call it every sample for the peaks of
        periods without event substeps (:meth:`contact_forces`)."""
        now, peak = self.contact_forces()
        x = self._x
        if self.params.conventional:
            d = np.zeros(8)
            K.race_detail(x, self._p, d)
            empty = np.zeros(0)
            return ContactSample(now[:1], peak[:1], d[3:4].copy(), empty, empty, float(x[12]), self.contact_energy)
        return ContactSample(now, peak, np.zeros(4), x[8:10].copy(), x[10:12].copy(), 0.0, self.contact_energy)

    def outputs(self) -> PlantOutputs:
        """Contact, magnet and AMB forces at t_k (see :class:`PlantOutputs`)."""
        o = self._out
        K.eval_outputs(self._x, self._cmd, int(self._iw[K.IW_MASK]), self._p, o)
        return PlantOutputs(
            t=self.t,
            contact_fx=o[K.O_FX:K.O_FX + 4].copy(), contact_fy=o[K.O_FY:K.O_FY + 4].copy(),
            pen_x=o[K.O_PX:K.O_PX + 4].copy(), pen_y=o[K.O_PY:K.O_PY + 4].copy(),
            magnet_force=o[K.O_FMAG:K.O_FMAG + 2].copy(), amb_force=o[K.O_AMB:K.O_AMB + 4].copy(),
            fxb=float(o[K.O_FXB]), fyb=float(o[K.O_FYB]), xa=float(o[K.O_XA]), ya=float(o[K.O_YA]),
        )

    def output_vector(self) -> np.ndarray:
        """Every output at t_k in one array (layout ``kernel.O_*``, what :meth:`outputs` unpacks), a copy: one
        kernel call and no per-field arrays (the plant node's /plant/state, every ``sim.state_decimation``
        samples)."""
        o = self._out
        K.eval_outputs(self._x, self._cmd, int(self._iw[K.IW_MASK]), self._p, o)
        return o.copy()

    def derivative(self, u: np.ndarray | None = None) -> np.ndarray:
        """dx/dt of the current state for the (saturated) currents ``u`` (default: the last applied ones)."""
        us = np.zeros(N_COMMAND)
        K.saturate(self._cmd if u is None else np.asarray(u, dtype=float), self._p, us)
        dx = np.zeros(N_STATE)
        K.rhs(self._x, us, int(self._iw[K.IW_MASK]), self._p, dx)
        return dx


def warm_up() -> float:
    """Compile (or load from numba's cache) every kernel the plant uses; return the seconds it took."""
    import time
    from dataclasses import replace

    from ntzcb_sim_node.core.params import CatcherParams

    t0 = time.perf_counter()
    sim = PlantSim(PlantParams(), support=Support.levitated())
    sim.sense()
    sim.advance(bias_currents(sim.params, sim.support))
    sim.outputs()
    sim.contact_sample()
    conv = PlantSim(replace(PlantParams(), catcher=CatcherParams("conventional")), support=Support.levitated())
    conv.advance(bias_currents(conv.params, conv.support))
    conv.contact_sample()
    sim.derivative()
    sim.true_measurement()
    return time.perf_counter() - t0


if __name__ == "__main__":
    import sys

    if sys.argv[1:] == ["--warm-up"]:
        print(f"numba kernels ready in {warm_up():.1f} s")
