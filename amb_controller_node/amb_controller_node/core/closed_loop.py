"""Closed-loop linear analysis: the plant's linear model with the PID law in the loop (no ROS).

The plant side is :mod:`ntzcb_sim_node.core.linear` (states, inputs, outputs and conventions are its); this
module closes it with the controller, continuous (the paper's eq. 4, A4d) or as the digital loop the bench
runs (ZOH plant, Tustin PID at ``pid.rate_hz``, extra samples of delay): closed-loop poles, growth rates,
the lowest stable rate, and the 1X unbalance response (``Y`` means ``y(t) = Re(Y e^{j Omega t})``, for
the digital loop at the sample instants ``t_k = k T``). It lives with the controller because it combines the
plant model (below) with the controller's discretisation; the controller node's start-up check uses it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import scipy.linalg as sla

from amb_controller_node.core.pid import DiscretePid, PidParams
from ntzcb_sim_node.core.linear import LinearPlant, linear_plant_model, rpm_to_rad_s, unbalance_phasor
from ntzcb_sim_node.core.params import AmbParams, PlantParams
from ntzcb_sim_node.core.state import Support

__all__ = [
    "DigitalSteadyState",
    "DiscreteLaw",
    "amb_dynamic_stiffness",
    "closed_loop_poles",
    "closed_loop_poles_continuous",
    "digital_steady_state",
    "growth_rates",
    "input_sensitivity",
    "min_stable_rate",
    "pedestal_mode",
    "stability_margin",
    "unbalance_response_continuous",
    "unbalance_response_digital",
]


# --------------------------------------------------------------------------------- continuous controller


def amb_dynamic_stiffness(params_amb: AmbParams, pid: PidParams, omega: float) -> tuple[float, float]:
    """Eq. (4): ``K = g Kec Re Gc(j w) - Kd`` [N/m], ``C = g Kec Im Gc(j w)/w`` [N s/m], g = sensor*amplifier gain."""
    gc = pid.gc(1j * omega)
    return pid.gain * params_amb.kec * gc.real - params_amb.kd, pid.gain * params_amb.kec * gc.imag / omega


def _pid_continuous_ss(pid: PidParams) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A4d realisation: zI' = e, zD' = (e - zD)/tau, i = g (kp e + ki zI + kd/tau (e - zD))."""
    tau, g = pid.tau_d, pid.gain
    ac = np.array([[0.0, 0.0], [0.0, -1.0 / tau]])
    bc = np.array([[1.0], [1.0 / tau]])
    cc = np.array([[g * pid.ki, -g * pid.kd / tau]])
    dc = np.array([[g * (pid.kp + pid.kd / tau)]])
    return ac, bc, cc, dc


def _controller_blocks(
    single: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], active: tuple[bool, ...]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[int]]:
    """Block-diagonal controller over the active channels: measurement i -> command i."""
    ac1, bc1, cc1, dc1 = single
    idx = [i for i, on in enumerate(active) if on]
    nc, m = ac1.shape[0], len(idx)
    ac = np.kron(np.eye(m), ac1)
    bc = np.zeros((nc * m, 4))
    cc = np.zeros((4, nc * m))
    dc = np.zeros((4, 4))
    for j, i in enumerate(idx):
        bc[j * nc : (j + 1) * nc, i] = bc1[:, 0]
        cc[i, j * nc : (j + 1) * nc] = cc1[0]
        dc[i, i] = dc1[0, 0]
    return ac, bc, cc, dc, idx


def _default_pid(pid: PidParams | None) -> PidParams:
    return pid if pid is not None else PidParams()


def closed_loop_poles_continuous(
    params: PlantParams, support: Support, pid: PidParams | None = None, speed_rpm: float | None = None
) -> np.ndarray:
    """Eigenvalues [1/s] of the continuous closed loop with the paper's PID (A4d) on the active channels."""
    m = linear_plant_model(params, support, speed_rpm)
    ac, bc, cc, dc, _ = _controller_blocks(_pid_continuous_ss(_default_pid(pid)), m.active)
    acl = np.block([[m.a + m.bu @ dc @ m.c, m.bu @ cc], [bc @ m.c, ac]])
    return np.linalg.eigvals(acl)


def unbalance_response_continuous(
    params: PlantParams, support: Support, speed_rpm: float, pid: PidParams | None = None, delay_s: float = 0.0
) -> np.ndarray:
    """Synchronous phasors Y (4,) [m] of ``y = [xb, yb, xs, ys]`` with the continuous PID in the loop (eq. 4).

    ``delay_s`` [s] (default 0 = the paper's model) multiplies the controller by ``e^{-j Omega delay_s}``:
    with ``delay_s = (d + 1/2) T`` this is the first-order equivalent of the ZOH digital loop.
    """
    m = linear_plant_model(params, support, speed_rpm)
    p = _default_pid(pid)
    omega = rpm_to_rad_s(speed_rpm)
    s = 1j * omega
    kdiag = np.array([p.gain * p.gc(s) * np.exp(-s * delay_s) if on else 0.0 for on in m.active])
    n = m.a.shape[0]
    # (s - A - Bu K C) X = Bw W
    x = np.linalg.solve(s * np.eye(n) - m.a - m.bu @ (kdiag[:, None] * m.c), m.bw @ unbalance_phasor(params, speed_rpm))
    return m.c @ x


# ------------------------------------------------------------------------------------------ digital loop


def _zoh(a: np.ndarray, b: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation: Phi = e^{AT}, Gamma = int_0^T e^{A s} ds B (augmented matrix exponential)."""
    n, m = a.shape[0], b.shape[1]
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = a
    aug[:n, n:] = b
    e = sla.expm(aug * t)
    return e[:n, :n], e[:n, n:]


def _rotating_input(a: np.ndarray, bw: np.ndarray, t: float, omega: float) -> np.ndarray:
    """Ed = int_0^T e^{A(T-s)} Bw e^{j Omega s} ds via the exponential of [[A, Bw], [0, j Omega I]] T."""
    n, m = a.shape[0], bw.shape[1]
    aug = np.zeros((n + m, n + m), dtype=complex)
    aug[:n, :n] = a
    aug[:n, n:] = bw
    aug[n:, n:] = 1j * omega * np.eye(m)
    return sla.expm(aug * t)[:n, n:]


@dataclass(frozen=True)
class DiscreteLaw:
    """Any linear per-axis discrete control law, as a state space at ``rate_hz`` [Hz]: per active channel
    ``xc[k+1] = ad xc[k] + bd v[k]``, ``i[k] = cd xc[k] + dd v[k]`` (``v`` its input [m], ``i`` the command [A];
    unsaturated, without offsets), the same law on every active channel, measurement i -> command i.

    Where the analysis takes ``pid``, a :class:`DiscreteLaw` may stand instead of a :class:`PidParams` (the
    Tustin PID is ``DiscreteLaw.of_pid(pid)``): another controller's law (e.g. ``examples/lead_pid``) gets
    the same stability check, poles and input sensitivity.
    """

    ad: np.ndarray  # (nc, nc)
    bd: np.ndarray  # (nc, 1)
    cd: np.ndarray  # (1, nc) [A/m]
    dd: np.ndarray  # (1, 1) [A/m]
    rate_hz: float

    def __post_init__(self) -> None:
        nc = np.shape(self.ad)[0]
        shapes = (np.shape(self.ad), np.shape(self.bd), np.shape(self.cd), np.shape(self.dd))
        if shapes != ((nc, nc), (nc, 1), (1, nc), (1, 1)):
            raise ValueError(f"a discrete law needs shapes (n,n), (n,1), (1,n), (1,1), got {shapes}")
        if not self.rate_hz > 0.0:
            raise ValueError(f"rate_hz must be > 0, got {self.rate_hz!r}")

    @staticmethod
    def of_pid(pid: PidParams) -> DiscreteLaw:
        """The paper's Tustin PID (:meth:`DiscretePid.state_space`) as a law."""
        return DiscreteLaw(*DiscretePid(pid).state_space(), rate_hz=pid.rate_hz)

    @property
    def period(self) -> float:
        """Sample period 1/rate_hz [s]."""
        return 1.0 / self.rate_hz

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return (np.asarray(self.ad, dtype=float), np.asarray(self.bd, dtype=float),
                np.asarray(self.cd, dtype=float), np.asarray(self.dd, dtype=float))

    def frequency_response(self, f_hz: float) -> complex:
        """``i/v`` [A/m] at ``z = exp(j 2 pi f_hz T)``."""
        ad, bd, cd, dd = self.state_space()
        z = np.exp(2j * math.pi * f_hz * self.period)
        return complex((cd @ np.linalg.solve(z * np.eye(ad.shape[0]) - ad, bd) + dd)[0, 0])


Law = PidParams | DiscreteLaw  # what the digital-loop analysis closes the plant with


def _law(pid: Law | None) -> DiscreteLaw:
    return pid if isinstance(pid, DiscreteLaw) else DiscreteLaw.of_pid(_default_pid(pid))


@dataclass(frozen=True)
class _DigitalLoop:
    acl: np.ndarray  # closed-loop transition matrix, state [x_plant, x_ctrl, delay buffer]
    plant: LinearPlant
    phi: np.ndarray
    n_plant: int
    n_ctrl: int
    idx: list[int]  # active channels
    delay: int
    period: float
    be: np.ndarray  # (ntot, 4) input of an additive signal e at the controller's input (v = C x + e)


def _digital_loop(
    params: PlantParams, support: Support, pid: Law, delay_samples: int, speed_rpm: float | None
) -> _DigitalLoop:
    """Sampled-data loop: y[k] = C x[k]; u[k] from the law (the Tustin PID: DiscretePid.state_space, or any
    :class:`DiscreteLaw`); the command of sample k acts over [k + d, k + d + 1) (ZOH) with d = ``delay_samples``."""
    if int(delay_samples) != delay_samples or delay_samples < 0:
        raise ValueError(f"delay_samples must be an integer >= 0, got {delay_samples!r}")
    d = int(delay_samples)
    m = linear_plant_model(params, support, speed_rpm)
    law = _law(pid)
    t = law.period
    phi, gam = _zoh(m.a, m.bu, t)
    ac, bc, cc, dc, idx = _controller_blocks(law.state_space(), m.active)
    n, nc, na = phi.shape[0], ac.shape[0], len(idx)
    sel = np.zeros((4, na))  # command of the active channels -> 4-vector
    for j, i in enumerate(idx):
        sel[i, j] = 1.0
    gam_a = gam @ sel  # (n, na)
    cu = sel.T @ cc  # (na, nc): u_active = cu xc + du y
    du = sel.T @ dc  # (na, 4)
    ntot = n + nc + d * na
    acl = np.zeros((ntot, ntot))
    acl[n : n + nc, :n] = bc @ m.c
    acl[n : n + nc, n : n + nc] = ac
    acl[:n, :n] = phi
    if d == 0:
        acl[:n, :n] += gam_a @ du @ m.c
        acl[:n, n : n + nc] = gam_a @ cu
    else:  # buffer slots b_1..b_d: b_1[k+1] = u[k], b_{j+1}[k+1] = b_j[k], applied u = b_d[k]
        o = n + nc
        acl[o : o + na, :n] = du @ m.c
        acl[o : o + na, n : n + nc] = cu
        for j in range(1, d):
            acl[o + j * na : o + (j + 1) * na, o + (j - 1) * na : o + j * na] = np.eye(na)
        acl[:n, o + (d - 1) * na : o + d * na] = gam_a
    # The controller sees v = C x + e: e enters wherever the measurement C x does (controller state, the
    # command: directly through Gamma with no delay, else into the first buffer slot).
    be = np.zeros((ntot, 4))
    be[n : n + nc, :] = bc
    if d == 0:
        be[:n, :] = gam_a @ du
    else:
        be[n + nc : n + nc + na, :] = du
    return _DigitalLoop(acl=acl, plant=m, phi=phi, n_plant=n, n_ctrl=nc, idx=idx, delay=d, period=t, be=be)


@dataclass(frozen=True)
class DigitalSteadyState:
    """Periodic steady state of the sampled-data loop at the sample instants: ``v[k] = Re(V e^{j Omega k T})``."""

    y: np.ndarray  # (4,) output phasors [m]
    x: np.ndarray  # (n,) plant state phasors (state.py order 0..n-1, deviations from statics)
    pid_state: np.ndarray  # (4, 3) phasors of each channel's DiscretePid state [I, D, e_prev] (0 if inactive)
    command: np.ndarray  # (4,) phasors of the computed command u[k] [A]
    buffer: np.ndarray  # (delay, 4) phasors of the delay buffer, oldest (applied next) last
    omega: float  # [rad/s]
    period: float  # [s]


def digital_steady_state(
    params: PlantParams, support: Support, pid: PidParams | None, speed_rpm: float, delay_samples: int = 0
) -> DigitalSteadyState:
    """Solve the sampled-data closed loop at ``z = e^{j Omega T}`` for the unbalance W (A3)."""
    p = _default_pid(pid)
    loop = _digital_loop(params, support, p, delay_samples, speed_rpm)
    omega = rpm_to_rad_s(speed_rpm)
    t = loop.period
    ed = _rotating_input(loop.plant.a, loop.plant.bw, t, omega) @ unbalance_phasor(params, speed_rpm)
    n, nc, na = loop.n_plant, loop.n_ctrl, len(loop.idx)
    e_cl = np.zeros(loop.acl.shape[0], dtype=complex)
    e_cl[:n] = ed
    z = complex(math.cos(omega * t), math.sin(omega * t))
    xcl = np.linalg.solve(z * np.eye(loop.acl.shape[0]) - loop.acl, e_cl)
    x = xcl[:n]
    y = loop.plant.c @ x
    pid_state = np.zeros((4, 3), dtype=complex)
    ncc = nc // max(na, 1)
    for j, i in enumerate(loop.idx):
        pid_state[i] = xcl[n + j * ncc : n + (j + 1) * ncc]
    _, _, cc1, dc1 = DiscretePid(p).state_space()
    command = np.zeros(4, dtype=complex)
    for i in loop.idx:
        command[i] = (cc1 @ pid_state[i])[0] + dc1[0, 0] * y[i]
    buffer = np.zeros((loop.delay, 4), dtype=complex)
    for j in range(loop.delay):
        for jj, i in enumerate(loop.idx):
            buffer[j, i] = xcl[n + nc + j * na + jj]
    return DigitalSteadyState(y=y, x=x, pid_state=pid_state, command=command, buffer=buffer, omega=omega, period=t)


def input_sensitivity(
    params: PlantParams,
    support: Support,
    pid: Law | None,
    freqs_hz: np.ndarray | list[float],
    delay_samples: int = 0,
    speed_rpm: float | None = None,
) -> np.ndarray:
    """Input sensitivity matrices Gs(z) (nf, 4, 4) of the sampled-data loop at ``z = e^{j 2 pi f T}``.

    An additive signal ``e[k]`` (4,) [m] at the controller's input (summed with the measured displacements
    ``y[k] = C x[k]``, before the control law: ISO 14839-3's injection point) gives the controller's input
    ``v = Gs e``; ``Gs = (I - G K)^-1 = S`` with G the sampled plant (command -> measurement) and K the PID
    law, i.e. ``1/(1 + L)`` per loop. ``Gs[:, i, i]`` is axis i's input sensitivity with the other loops
    closed (the order of :data:`~amb_controller_node.core.pid.CHANNELS`: xb, yb, xs, ys); an inactive channel
    (no command) has ``Gs_ii = 1``. Same loop as :func:`closed_loop_poles` (ZOH, Tustin, ``delay_samples``);
    ``pid`` may be any :class:`DiscreteLaw`.
    """
    loop = _digital_loop(params, support, _law(pid), delay_samples, speed_rpm)
    n, ntot = loop.n_plant, loop.acl.shape[0]
    cv = np.zeros((4, ntot))
    cv[:, :n] = loop.plant.c
    f = np.atleast_1d(np.asarray(freqs_hz, dtype=float))
    out = np.empty((len(f), 4, 4), dtype=complex)
    # diagonalise once (the loop matrix is small and its eigenvectors well conditioned away from defective
    # pole pairs); fall back to a solve per frequency when it is not
    lam, vec = np.linalg.eig(loop.acl)
    if np.linalg.cond(vec) < 1e6:
        left = cv @ vec
        right = np.linalg.solve(vec, loop.be)
        for i, fi in enumerate(f):
            z = np.exp(2j * math.pi * fi * loop.period)
            out[i] = (left / (z - lam)) @ right + np.eye(4)
    else:  # pragma: no cover - a defective loop matrix
        eye = np.eye(ntot)
        for i, fi in enumerate(f):
            z = np.exp(2j * math.pi * fi * loop.period)
            out[i] = cv @ np.linalg.solve(z * eye - loop.acl, loop.be) + np.eye(4)
    return out


def unbalance_response_digital(
    params: PlantParams, support: Support, pid: PidParams | None, speed_rpm: float, delay_samples: int = 0
) -> np.ndarray:
    """Phasors Y (4,) [m] of the sampled outputs ``y[k] = Re(Y e^{j Omega t_k})`` of the sampled-data loop
    (continuous plant, ZOH, Tustin PID at ``pid.rate_hz``, ``delay_samples`` extra samples of delay)."""
    return digital_steady_state(params, support, pid, speed_rpm, delay_samples).y


def closed_loop_poles(
    params: PlantParams,
    support: Support,
    pid: Law | None = None,
    delay_samples: int = 0,
    speed_rpm: float | None = None,
) -> np.ndarray:
    """Eigenvalues z of the sampled-data closed loop (unsaturated, linearised; ``pid``: the PID or any law)."""
    return np.linalg.eigvals(_digital_loop(params, support, _law(pid), delay_samples, speed_rpm).acl)


def stability_margin(
    params: PlantParams,
    support: Support,
    pid: PidParams | None = None,
    delay_samples: int = 0,
    speed_rpm: float | None = None,
) -> float:
    """``1 - max|z|`` of the digital closed loop: positive = asymptotically stable.

    Note: with the paper's integrator the slowest poles (s ~ -0.9 1/s) dominate this number at any
    practical rate (at 20 kHz it is ~4.5e-5 even when every fast mode is well damped); see
    :func:`growth_rates` for the continuous-equivalent ``ln(z)/T`` of every pole.
    """
    return 1.0 - float(np.max(np.abs(closed_loop_poles(params, support, pid, delay_samples, speed_rpm))))


def growth_rates(
    params: PlantParams,
    support: Support,
    pid: Law | None = None,
    delay_samples: int = 0,
    speed_rpm: float | None = None,
) -> np.ndarray:
    """Continuous-equivalent poles ``s = ln(z)/T`` [1/s] of the digital loop, sorted by decreasing real part
    (``Re s > 0``: growing).  Poles at z = 0 (pure delays) are dropped. ``pid``: the PID or any law."""
    p = _law(pid)
    z = closed_loop_poles(params, support, p, delay_samples, speed_rpm)
    z = z[np.abs(z) > 1e-300]
    s = np.log(z.astype(complex)) * p.rate_hz
    return s[np.argsort(-s.real)]


def min_stable_rate(
    params: PlantParams,
    support: Support,
    pid: PidParams | None = None,
    delay_samples: int = 0,
    speed_rpm: float | None = None,
    growth_tol: float = 0.0,
    lo_hz: float = 500.0,
    hi_hz: float = 1.0e6,
    rtol: float = 1e-4,
    n_grid: int = 60,
) -> float:
    """Lowest control rate [Hz] above which the digital loop is stable (``pid.rate_hz`` is overridden).

    "Stable" means every pole has ``ln|z|/T <= growth_tol`` [1/s] (``growth_tol = 0``: strictly
    ``max|z| < 1``).  A small positive ``growth_tol`` ignores modes that are (marginally) unstable at
    every rate, e.g. the engaged ks = 1e3 pedestal mode (growth ~5e-5 1/s, from the integrator's negative
    damping below sqrt(ki/kd) = 16.5 Hz; it is unstable in the continuous loop too).
    Stability need not be monotonic in the rate, so the margin is first scanned on a log grid; the last
    unstable -> stable transition (all higher grid points stable) is then refined by bisection.
    Returns ``lo_hz`` if every grid point is stable and ``math.inf`` if ``hi_hz`` is unstable.
    """
    p = _default_pid(pid)

    def stable(rate: float) -> bool:
        poles = closed_loop_poles(params, support, replace(p, rate_hz=rate), delay_samples, speed_rpm)
        zmax = float(np.max(np.abs(poles)))
        return math.log(zmax) * rate <= growth_tol if zmax > 0.0 else True

    grid = np.geomspace(lo_hz, hi_hz, n_grid)
    ok = [stable(float(f)) for f in grid]
    if not ok[-1]:
        return math.inf
    j = len(ok) - 1
    while j > 0 and ok[j - 1]:
        j -= 1
    if j == 0:
        return float(lo_hz)
    lo, hi = float(grid[j - 1]), float(grid[j])
    while hi - lo > rtol * hi:
        mid = math.sqrt(lo * hi)
        if stable(mid):
            hi = mid
        else:
            lo = mid
    return hi


def pedestal_mode(
    params: PlantParams,
    pid: PidParams | None = None,
    delay_samples: int = 0,
    speed_rpm: float | None = None,
) -> tuple[float, float]:
    """Frequency [Hz] and damping ratio ζ = −Re s/|s| of the engaged catcher's pedestal mode in the digital loop.

    The pedestal mode is the clamped assembly (journal and both MSPs, on the springs 2 ks and the rail
    damping) swinging in x while the rotor pivots about the right AMB (docs/model.md B6; ~7.7 Hz for the
    paper's values). It is identified among the oscillatory poles ``s = ln(z)/T`` as the one whose mode
    shape has the largest ratio of the journal's x motion at b to the motion at the right sensor s and in y.
    Damped beyond critical (rail damping above about 40 N s/m) it is a real pole: frequency 0, ζ = 1.
    """
    p = _default_pid(pid)
    loop = _digital_loop(params, Support.ntzcb(), p, delay_samples, speed_rpm)
    z, vec = np.linalg.eig(loop.acl)
    r = params.rotor
    best, best_ratio = None, -1.0
    for i, zi in enumerate(z):
        if abs(zi) < 1e-300:
            continue
        s = complex(np.log(complex(zi))) * p.rate_hz
        if s.imag < 0.0:  # the conjugate of a pole counted already (real poles: an overdamped pedestal)
            continue
        v = vec[: loop.n_plant, i]
        xb, yb, xs = v[0] - r.lb * v[3], v[1] + r.lb * v[2], v[0] + r.ls * v[3]
        ratio = abs(xb) / (abs(xs) + abs(yb) + 1e-300)
        if ratio > best_ratio:
            best, best_ratio = s, ratio
    if best is None:  # pragma: no cover - the engaged loop always has the pedestal pair
        raise ValueError("no oscillatory pole in the engaged loop")
    return best.imag / (2.0 * math.pi), -best.real / abs(best)
