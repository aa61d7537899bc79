"""Linear analysis of the AMB / NTZCB rotor about its static equilibrium (no ROS).

Conventions are those of ``shared/paper/model-notes.md`` (section and assumption numbers below refer to it):

* states ``x = [q, q_dot]`` with ``q = [xc, yc, theta_x, theta_y]`` (section 1), plus
  ``[xp1, xp2, vp1, vp2]`` (MSP deviations, positive towards the race, A5b) when the NTZCB is engaged;
  every state is a deviation from the static equilibrium of section 5 (A11);
* inputs ``u = [i_xb, i_yb, i_xa, i_ya]`` [A] (current deviations from the bias; an inactive AMB has a
  zero column), disturbance ``w = [wx, wy]`` [N] = unbalance force at the mass centre, outputs
  ``y = [xb, yb, xs, ys]`` [m] (times the sensor gain);
* rotor eq. (1) ``M q'' + G q' = T_b^T F_b + T_a^T F_a + T_0^T w`` with ``T(z) = [[1,0,0,z],[0,1,-z,0]]``;
* AMB (eq. 4, A4b/A4c): ``F = -Kec*i + Kd*x`` with x the sensor displacement (``kd_on="sensor"``) or the
  actuator displacement (``kd_on="actuator"``); the left AMB (section 9) is collocated at b;
* NTZCB (eqs. 2, 6, A5c): per active edge ``dF = k_edge*d(sigma) + c_edge*d(sigma_dot)`` with
  ``k_edge = (10/9) Kc sigma0^(1/9)`` and ``c_edge = 1.5 kappa F0`` at the static state of section 5
  (computed here independently of ``statics.py``); the upper y edges are open at the static state;
* unbalance (A3): ``w = -mr er Omega^2 (cos Omega t, sin Omega t) = Re(W e^{j Omega t})`` with
  ``W = -mr er Omega^2 [1, -j]`` (a forward-rotating force);
* phasors: a returned ``Y`` means ``y(t) = Re(Y e^{j Omega t})`` (for the digital loop: at the sample
  instants ``t_k = k T``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import scipy.linalg as sla

from amb_controller_node.pid import DiscretePid, PidParams

from .params import AmbParams, PlantParams
from .state import Support

__all__ = [
    "DigitalSteadyState",
    "LinearPlant",
    "NtzcbStatics",
    "amb_dynamic_stiffness",
    "closed_loop_poles",
    "closed_loop_poles_continuous",
    "digital_steady_state",
    "growth_rates",
    "linear_plant",
    "linear_plant_model",
    "min_stable_rate",
    "ntzcb_statics",
    "open_loop_unstable_rate",
    "rpm_to_rad_s",
    "stability_margin",
    "static_rotor_q",
    "unbalance_phasor",
    "unbalance_response_continuous",
    "unbalance_response_digital",
]


def rpm_to_rad_s(speed_rpm: float) -> float:
    """Spin speed [rev/min] -> [rad/s]."""
    return float(speed_rpm) * 2.0 * math.pi / 60.0


def _station(z: float) -> np.ndarray:
    """T(z): (x, y) displacement of the axis point at z from q (section 1), shape (2, 4)."""
    return np.array([[1.0, 0.0, 0.0, z], [0.0, 1.0, -z, 0.0]])


# ---------------------------------------------------------------------------------------------- statics


@dataclass(frozen=True)
class NtzcbStatics:
    """Static contact state of the engaged NTZCB (section 5, A8, A10). Forces [N], lengths [m]."""

    magnet_force: float  # Fm per MSP
    load_b: float  # Wb = mr g La/(La+Lb), carried by the two lower edges
    preload_x: float  # F0x per x edge (all four edges)
    pen_x: float  # sigma0x: x penetration per edge
    k_x: float  # (10/9) Kc sigma0x^(1/9) per x edge [N/m]
    c_x: float  # 1.5 kappa F0x per x edge [N s/m]
    xp0: float  # static MSP displacement from the free-spring position = delta_b0 + sigma0x
    load_y: float  # y force per lower edge = Wb/2
    pen_y: float  # sigma0y: y penetration of each lower edge
    k_y: float  # per lower edge [N/m]
    c_y: float  # per lower edge [N s/m]
    yb0: float  # static journal height at b = -sigma0y (upper edges open by this much)


def ntzcb_statics(params: PlantParams) -> NtzcbStatics:
    """Solve ``ks(delta_b0 + s) + 2 Kc s^(10/9) = Fm`` per MSP and the lower-edge y penetration from Wb."""
    r, nt = params.rotor, params.ntzcb
    kc, ks, fm, d0 = nt.kc, nt.spring_stiffness, nt.magnet_force, nt.clearance
    if ks * d0 >= fm:
        raise ValueError(f"spring preload ks*delta_b0 = {ks * d0} N >= Fm = {fm} N: the MSPs do not reach the race")

    def f(s: float) -> float:
        return ks * (d0 + s) + 2.0 * kc * s ** (10.0 / 9.0) - fm

    s = ((fm - ks * d0) / (2.0 * kc)) ** 0.9  # upper bound (spring force neglected)
    for _ in range(60):  # Newton from above on a convex increasing function: monotone convergence
        step = f(s) / (ks + (20.0 / 9.0) * kc * s ** (1.0 / 9.0))
        s -= step
        if abs(step) <= 1e-16 * s:
            break
    f0x = kc * s ** (10.0 / 9.0)
    wb = r.mass * r.gravity * r.la / (r.la + r.lb)
    fy = 0.5 * wb
    sy = (fy / kc) ** 0.9
    return NtzcbStatics(
        magnet_force=fm,
        load_b=wb,
        preload_x=f0x,
        pen_x=s,
        k_x=(10.0 / 9.0) * kc * s ** (1.0 / 9.0),
        c_x=1.5 * nt.kappa * f0x,
        xp0=d0 + s,
        load_y=fy,
        pen_y=sy,
        k_y=(10.0 / 9.0) * kc * sy ** (1.0 / 9.0) if sy > 0.0 else 0.0,
        c_y=1.5 * nt.kappa * fy,
        yb0=-sy,
    )


def static_rotor_q(params: PlantParams, support: Support) -> np.ndarray:
    """Static rotor coordinates q (A10): xs = ys = 0 (integrator); xb = 0; yb = yb0 (NTZCB) or 0 (AMB)."""
    r = params.rotor
    yb = ntzcb_statics(params).yb0 if (support.magnet and not support.left_amb) else 0.0
    xb, xs, ys = 0.0, 0.0, 0.0
    length = r.lb + r.ls
    return np.array(
        [(r.ls * xb + r.lb * xs) / length, (r.ls * yb + r.lb * ys) / length, (yb - ys) / length, (xs - xb) / length]
    )


# ------------------------------------------------------------------------------------------ plant model


@dataclass(frozen=True)
class LinearPlant:
    """Continuous linear plant ``x' = A x + Bu u + Bw w``, ``y = C x`` (module docstring for the layout)."""

    a: np.ndarray  # (n, n)
    bu: np.ndarray  # (n, 4)
    bw: np.ndarray  # (n, 2)
    c: np.ndarray  # (4, n)
    active: tuple[bool, bool, bool, bool]  # which command channels drive a force
    engaged: bool  # NTZCB states xp1, xp2, vp1, vp2 present (indices 8..11)


def linear_plant_model(params: PlantParams, support: Support, speed_rpm: float | None = None) -> LinearPlant:
    """Assemble the linear plant about the static state; ``speed_rpm`` (default ``params.rotor.speed_rpm``)
    sets the gyroscopic matrix G(Omega)."""
    r, amb = params.rotor, params.amb
    omega = rpm_to_rad_s(r.speed_rpm if speed_rpm is None else speed_rpm)
    engaged = bool(support.magnet)
    if engaged and params.ntzcb.contact_model not in ("paper", "paper_strict"):
        # "paper" and "paper_strict" differ only by the wedge limit, inactive at the static state
        raise NotImplementedError("linear analysis implements the paper's separate x/y edge contacts (A5c) only")
    if engaged and not support.right_amb:
        raise ValueError("NTZCB static state needs the right AMB integrator (A10): support.right_amb must be True")
    npos = 6 if engaged else 4
    tb, ts, ta, t0 = _station(-r.lb), _station(r.ls), _station(r.la), _station(0.0)
    tkd = ts if amb.kd_on == "sensor" else ta

    mass = np.zeros((npos, npos))
    mass[:4, :4] = np.diag([r.mass, r.mass, r.inertia_transverse, r.inertia_transverse])
    stiff = np.zeros((npos, npos))  # generalised force = -stiff p - damp p' + fu u + fw w
    damp = np.zeros((npos, npos))
    jw = r.inertia_polar * omega
    damp[2, 3] += jw  # J th_x'' + Jz Omega th_y' = ...
    damp[3, 2] -= jw  # J th_y'' - Jz Omega th_x' = ...
    fu = np.zeros((npos, 4))
    fw = np.zeros((npos, 2))
    fw[:4, :] = t0.T

    def embed(t: np.ndarray) -> np.ndarray:
        out = np.zeros((t.shape[0], npos))
        out[:, :4] = t
        return out

    if support.right_amb:
        stiff -= amb.kd * embed(ta).T @ embed(tkd)
        fu[:4, 2:4] = -amb.kec * ta.T
    if support.left_amb:  # collocated left AMB (section 9)
        stiff -= amb.kd * embed(tb).T @ embed(tb)
        fu[:4, 0:2] = -amb.kec * tb.T
    if engaged:
        st = ntzcb_statics(params)
        nt = params.ntzcb
        mass[4, 4] = mass[5, 5] = nt.msp_mass
        stiff[4, 4] += nt.spring_stiffness
        stiff[5, 5] += nt.spring_stiffness
        g1 = np.zeros(npos)  # sigma_x1 = sigma_x2 = xp1 - xb  (edges of MSP1)
        g1[:4] = -tb[0]
        g1[4] = 1.0
        g3 = np.zeros(npos)  # sigma_x3 = sigma_x4 = xp2 + xb  (edges of MSP2)
        g3[:4] = tb[0]
        g3[5] = 1.0
        for g in (g1, g3):  # two edges per MSP, generalised force -g * f
            stiff += 2.0 * st.k_x * np.outer(g, g)
            damp += 2.0 * st.c_x * np.outer(g, g)
        if not support.left_amb:  # with the left AMB on as well, the AMBs carry the weight: y edges unloaded
            gy = embed(tb)[1]  # lower edges: sigma_y = -yb, force on the journal +2(k sigma + c sigma')
            stiff += 2.0 * st.k_y * np.outer(gy, gy)
            damp += 2.0 * st.c_y * np.outer(gy, gy)

    minv = np.linalg.inv(mass)
    n = 2 * npos
    a = np.zeros((n, n))
    a[:npos, npos:] = np.eye(npos)
    a[npos:, :npos] = -minv @ stiff
    a[npos:, npos:] = -minv @ damp
    bu = np.vstack([np.zeros((npos, 4)), minv @ fu])
    bw = np.vstack([np.zeros((npos, 2)), minv @ fw])
    c = np.zeros((4, n))
    c[0:2, :4] = tb
    c[2:4, :4] = ts
    c *= params.sensor.gain
    active = (bool(support.left_amb), bool(support.left_amb), bool(support.right_amb), bool(support.right_amb))
    if engaged:  # reorder to the state.py layout: q, q', xp1, xp2, vp1, vp2
        perm = [0, 1, 2, 3, 6, 7, 8, 9, 4, 5, 10, 11]
        a = a[np.ix_(perm, perm)]
        bu, bw, c = bu[perm], bw[perm], c[:, perm]
    return LinearPlant(a=a, bu=bu, bw=bw, c=c, active=active, engaged=engaged)


def linear_plant(
    params: PlantParams, support: Support, speed_rpm: float | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Continuous state space ``(A, Bu, Bw, C)`` about the static equilibrium (see the module docstring)."""
    m = linear_plant_model(params, support, speed_rpm)
    return m.a, m.bu, m.bw, m.c


def unbalance_phasor(params: PlantParams, speed_rpm: float) -> np.ndarray:
    """W such that the unbalance force is ``w(t) = Re(W e^{j Omega t})`` [N] (A3): ``-mr er Omega^2 [1, -j]``."""
    omega = rpm_to_rad_s(speed_rpm)
    f = -params.rotor.mass * params.rotor.unbalance * omega**2
    return np.array([f, -1j * f])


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
class _DigitalLoop:
    acl: np.ndarray  # closed-loop transition matrix, state [x_plant, x_ctrl, delay buffer]
    plant: LinearPlant
    phi: np.ndarray
    n_plant: int
    n_ctrl: int
    idx: list[int]  # active channels
    delay: int
    period: float


def _digital_loop(
    params: PlantParams, support: Support, pid: PidParams, delay_samples: int, speed_rpm: float | None
) -> _DigitalLoop:
    """Sampled-data loop: y[k] = C x[k]; u[k] from the Tustin PID (DiscretePid.state_space); the command of
    sample k acts over [k + d, k + d + 1) (ZOH) with d = ``delay_samples``."""
    if int(delay_samples) != delay_samples or delay_samples < 0:
        raise ValueError(f"delay_samples must be an integer >= 0, got {delay_samples!r}")
    d = int(delay_samples)
    m = linear_plant_model(params, support, speed_rpm)
    t = pid.period
    phi, gam = _zoh(m.a, m.bu, t)
    ac, bc, cc, dc, idx = _controller_blocks(DiscretePid(pid).state_space(), m.active)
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
    return _DigitalLoop(acl=acl, plant=m, phi=phi, n_plant=n, n_ctrl=nc, idx=idx, delay=d, period=t)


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


def unbalance_response_digital(
    params: PlantParams, support: Support, pid: PidParams | None, speed_rpm: float, delay_samples: int = 0
) -> np.ndarray:
    """Phasors Y (4,) [m] of the sampled outputs ``y[k] = Re(Y e^{j Omega t_k})`` of the sampled-data loop
    (continuous plant, ZOH, Tustin PID at ``pid.rate_hz``, ``delay_samples`` extra samples of delay)."""
    return digital_steady_state(params, support, pid, speed_rpm, delay_samples).y


def closed_loop_poles(
    params: PlantParams,
    support: Support,
    pid: PidParams | None = None,
    delay_samples: int = 0,
    speed_rpm: float | None = None,
) -> np.ndarray:
    """Eigenvalues z of the sampled-data closed loop (unsaturated, linearised)."""
    return np.linalg.eigvals(_digital_loop(params, support, _default_pid(pid), delay_samples, speed_rpm).acl)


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
    pid: PidParams | None = None,
    delay_samples: int = 0,
    speed_rpm: float | None = None,
) -> np.ndarray:
    """Continuous-equivalent poles ``s = ln(z)/T`` [1/s] of the digital loop, sorted by decreasing real part
    (``Re s > 0``: growing).  Poles at z = 0 (pure delays) are dropped."""
    p = _default_pid(pid)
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


def open_loop_unstable_rate(params: PlantParams, speed_rpm: float | None = None) -> float:
    """Largest real eigenvalue [1/s] of the levitated rotor with constant bias currents (both -Kd springs)."""
    m = linear_plant_model(params, Support.levitated(), speed_rpm)
    return float(np.max(np.linalg.eigvals(m.a).real))
