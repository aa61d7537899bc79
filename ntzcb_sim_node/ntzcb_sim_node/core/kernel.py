"""Numba kernel of the plant: right-hand side of the nonlinear ODE and a fixed-step RK4 integrator.

Everything here is ``@njit(cache=True)`` with the default (strict IEEE) floating point, so the same inputs
give the same bits. No ROS, no Python objects: the state is the float64 vector of :mod:`.state`, the
parameters are the packed float64 array of :func:`pack_params`, the supports an integer bit mask.

Equations (docs/model.md §§2-4, SI units; x horizontal = MSP direction, y up, spin +z):

* Rotor, eq. (1) in ``q = [xc, yc, θx, θy]`` (A2, A3)::

      mr ẍc = Fxb + Fxa + Fux
      mr ÿc = Fyb + Fya + Fuy − mr g
      J θ̈x  =  Lb Fyb − La Fya − Jz (Ω θ̇y + Ω̇ θy)
      J θ̈y  = −Lb Fxb + La Fxa + Jz (Ω θ̇x + Ω̇ θx)

  with the static unbalance at the mass centre ``(Fux, Fuy) = −mr er (Ω² cos φ + Ω̇ sin φ, Ω² sin φ − Ω̇ cos φ)``
  (the paper's sign, A3; the Ω̇ terms only act during a spin-down) and ``φ̇ = Ω``.
* Points of the axis: ``x(z) = xc + z θy``, ``y(z) = yc − z θx``; b at ``z = −Lb``, s at ``+Ls``, a at ``+La``.
* Radial AMBs, eq. (4) linearised (A4b/A4c): right ``Fa = −Kec i_a + Kd x_s`` (``kd_on="sensor"``) or
  ``+ Kd x_a`` (``"actuator"``); left (model §9 B1, collocated) ``Fb_amb = −Kec i_b + Kd x_b``. ``i`` is the
  command ``u = [i_xb, i_yb, i_xa, i_ya]`` clipped to ±``amb.current_limit``. A disabled AMB gives no force.
* NTZCB, eqs. (2), (3), (6) and the §4 table via :func:`.contacts.edge_contacts`::

      mp ẍp1 + ks xp1 = Fm mag² − (fx1 + fx2) − Fr(ẋp1),   mp ẍp2 + ks xp2 = Fm mag² − (fx3 + fx4) − Fr(ẋp2)
      Fr(v) = c_rail v + F_rail tanh(v / v0)                 (pedestal rail, model §9 B6; 0 for the paper)
      τ ṁag = (1 if magnet energised else 0) − mag          (coil current, normalised; B ∝ i so F ∝ mag²)

* Speed: ``Ω̇ = −spin_down_rate`` while the spin-down bit is set and Ω > 0, else 0; Ω is clipped at 0.

Support mask bits: 1 = left AMB, 2 = right AMB, 4 = magnet (``Support.as_int()``), 8 = spin-down active.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ntzcb_sim_node.core.contacts import ANGLED, EXP_FORCE, PAPER_STRICT, edge_contacts, model_code
from ntzcb_sim_node.core.params import PlantParams
from ntzcb_sim_node.core.state import MAG, N_STATE, OMEGA, PHI, TIME
from ntzcb_sim_node.core.touchdown import race_contact

# ---- packed parameter array layout ------------------------------------------------------------------------
P_INV_M = 0  # 1/mr [1/kg]
P_INV_J = 1  # 1/J [1/(kg m^2)]
P_JZ = 2  # Jz [kg m^2]
P_M_ER = 3  # mr er [kg m]
P_LB = 4  # [m]
P_LS = 5  # [m]
P_LA = 6  # [m]
P_G = 7  # gravity [m/s^2]
P_SPIN_RATE = 8  # spin-down deceleration [rad/s^2]
P_KD = 9  # AMB negative stiffness [N/m]
P_KEC = 10  # AMB current stiffness [N/A]
P_ILIM = 11  # current saturation [A]
P_KD_ACT = 12  # 1.0: Kd acts on x_a ("actuator"), 0.0: on x_s ("sensor")
P_INV_MP = 13  # 1/mp [1/kg]
P_KS = 14  # MSP spring [N/m]
P_KC = 15  # Hertz constant Kc [N/m^(10/9)]
P_K15 = 16  # 1.5 kappa [s/m]
P_DB0 = 17  # delta_b0 [m]
P_FM = 18  # magnet force per MSP at full coil current [N]
P_INV_TAU = 19  # 1/coil time constant [1/s]
P_MODEL = 20  # contact model code (contacts.PAPER_STRICT / PAPER_RAMP / ANGLED)
P_COS = 21  # cos(edge angle)
P_SIN = 22  # sin(edge angle)
P_COT = 23  # cot(edge angle)
P_M = 24  # mr [kg]
P_J = 25  # J [kg m^2]
P_MP = 26  # mp [kg]
P_I_ABSURD = 27  # a command entry beyond this is absurd (an amplifier fault): ABSURD_CURRENT_FACTOR * limit [A]
P_PEN_MAX = 28  # largest trusted contact penetration (ntzcb.max_penetration) [m]
P_RAIL_C = 29  # viscous damping of each MSP on its rail (ntzcb.rail_damping) [N s/m]
P_RAIL_F = 30  # Coulomb friction force of each MSP on its rail (ntzcb.rail_friction) [N]
P_RAIL_INV_V0 = 31  # 1 / regularisation speed of the rail friction (ntzcb.rail_friction_speed) [s/m]
P_CATCHER = 32  # catcher kind: CATCHER_NTZCB or CATCHER_CONVENTIONAL (catcher.kind)
P_CB_C = 33  # conventional_cb: radial clearance c [m]
P_CB_RJ = 34  # journal radius Rj [m]
P_CB_RR = 35  # race radius Rr = Rj + c [m]
P_CB_K = 36  # contact stiffness K [N/m^e]
P_CB_E = 37  # contact exponent e
P_CB_K15 = 38  # 1.5 κ [s/m]
P_CB_MU = 39  # friction coefficient μ
P_CB_INV_V0 = 40  # 1 / friction regularisation speed [s/m]
P_CB_INV_JR = 41  # 1 / race inertia [1/(kg m^2)]
P_CB_TD = 42  # drag torque [N m]
P_CB_KH = 43  # housing stiffness [N/m]
P_CB_CH = 44  # housing damping [N s/m]
P_CB_INV_MR = 45  # 1 / bearing mass [1/kg]
N_PARAMS = 46

CATCHER_NTZCB = 0
CATCHER_CONVENTIONAL = 1
DRAG_SPEED = 1.0  # [rad/s] the race's drag torque is regularised as T tanh(ω_r / DRAG_SPEED)

ABSURD_CURRENT_FACTOR = 10.0  # |i| > 10 x amb.current_limit: not a control current, a broken command

# advance_kernel result codes: 1, 2 = nothing committed; otherwise a bit set of warnings on a committed step
ADV_BAD_COMMAND = 1  # a command entry is not finite
ADV_DIVERGED = 2  # the integrated state is not finite
ADV_ABSURD_COMMAND = 4  # a command entry exceeded P_I_ABSURD (applied saturated, like any current)
ADV_PENETRATION = 8  # a contact penetration of the new state exceeds P_PEN_MAX

MASK_LEFT = 1
MASK_RIGHT = 2
MASK_MAGNET = 4
MASK_SPIN_DOWN = 8

# ---- outputs array layout (eval_outputs) -------------------------------------------------------------------
O_FX = 0  # 4 x-force magnitudes per edge [N]
O_FY = 4  # 4 y-force magnitudes per edge [N]
O_PX = 8  # 4 x(-law) penetrations [m]
O_PY = 12  # 4 y(-law) penetrations [m]
O_FMAG = 16  # 2 magnet forces (MSP1, MSP2) [N]
O_AMB = 18  # 4 AMB forces [Fxb, Fyb, Fxa, Fya] [N]
O_FXB = 22  # contact resultant on the journal, x [N]
O_FYB = 23  # contact resultant, y [N]
O_XA = 24  # displacement at the AMB a, x [m]
O_YA = 25  # displacement at the AMB a, y [m]
N_OUT = 26


def pack_params(params: PlantParams) -> np.ndarray:
    """Pack a :class:`PlantParams` into the float64 array read by the kernel (built once per simulation)."""
    r, a, n = params.rotor, params.amb, params.ntzcb
    alpha = math.radians(n.edge_angle_deg)
    p = np.zeros(N_PARAMS)
    p[P_INV_M] = 1.0 / r.mass
    p[P_INV_J] = 1.0 / r.inertia_transverse
    p[P_JZ] = r.inertia_polar
    p[P_M_ER] = r.mass * r.unbalance
    p[P_LB] = r.lb
    p[P_LS] = r.ls
    p[P_LA] = r.la
    p[P_G] = r.gravity
    p[P_SPIN_RATE] = r.spin_down_rate
    p[P_KD] = a.kd
    p[P_KEC] = a.kec
    p[P_ILIM] = a.current_limit
    p[P_KD_ACT] = 1.0 if a.kd_on == "actuator" else 0.0
    p[P_INV_MP] = 1.0 / n.msp_mass
    p[P_KS] = n.spring_stiffness
    p[P_KC] = n.kc
    p[P_K15] = 1.5 * n.kappa
    p[P_DB0] = n.clearance
    p[P_FM] = n.magnet_force
    p[P_INV_TAU] = 1.0 / n.coil_time_constant
    p[P_MODEL] = float(model_code(n.contact_model))
    p[P_COS] = math.cos(alpha)
    p[P_SIN] = math.sin(alpha)
    p[P_COT] = 1.0 / math.tan(alpha)
    p[P_M] = r.mass
    p[P_J] = r.inertia_transverse
    p[P_MP] = n.msp_mass
    p[P_I_ABSURD] = ABSURD_CURRENT_FACTOR * a.current_limit
    p[P_PEN_MAX] = n.max_penetration
    p[P_RAIL_C] = n.rail_damping
    p[P_RAIL_F] = n.rail_friction
    p[P_RAIL_INV_V0] = 1.0 / n.rail_friction_speed
    cb = params.conventional_cb
    p[P_CATCHER] = float(CATCHER_CONVENTIONAL if params.conventional else CATCHER_NTZCB)
    p[P_CB_C] = cb.clearance
    p[P_CB_RJ] = cb.journal_radius
    p[P_CB_RR] = cb.journal_radius + cb.clearance
    p[P_CB_K] = cb.contact_stiffness
    p[P_CB_E] = cb.contact_exponent
    p[P_CB_K15] = 1.5 * cb.contact_damping
    p[P_CB_MU] = cb.friction
    p[P_CB_INV_V0] = 1.0 / cb.friction_speed
    p[P_CB_INV_JR] = 1.0 / cb.race_inertia
    p[P_CB_TD] = cb.drag_torque
    p[P_CB_KH] = cb.housing_stiffness
    p[P_CB_CH] = cb.housing_damping
    p[P_CB_INV_MR] = 1.0 / cb.bearing_mass
    if params.conventional:
        p[P_PEN_MAX] = cb.max_penetration
    return p


@njit(cache=True)
def _contacts(x: np.ndarray, p: np.ndarray) -> tuple[float, float, float, float, float, float, float, float,
                                                     float, float, float, float, float, float, float, float]:
    """Edge contact forces/penetrations of state ``x`` (see :func:`.contacts.edge_contacts`)."""
    lb = p[P_LB]
    return edge_contacts(x[0] - lb * x[3], x[1] + lb * x[2], x[4] - lb * x[7], x[5] + lb * x[6],
                         x[8], x[9], x[10], x[11], p[P_KC], p[P_K15], p[P_DB0],
                         int(p[P_MODEL]), p[P_COS], p[P_SIN], p[P_COT])


@njit(cache=True, inline="always")
def _amb(xc: float, yc: float, thx: float, thy: float, u0: float, u1: float, u2: float, u3: float, mask: int,
         kd: float, kec: float, lb: float, z: float) -> tuple[float, float, float, float]:
    """AMB forces [Fxb, Fyb, Fxa, Fya] [N] for saturated currents [A]; ``z`` = station of the right Kd term."""
    fxb = 0.0
    fyb = 0.0
    fxa = 0.0
    fya = 0.0
    if mask & MASK_RIGHT:
        fxa = -kec * u2 + kd * (xc + z * thy)
        fya = -kec * u3 + kd * (yc - z * thx)
    if mask & MASK_LEFT:
        fxb = -kec * u0 + kd * (xc - lb * thy)
        fyb = -kec * u1 + kd * (yc + lb * thx)
    return fxb, fyb, fxa, fya


@njit(cache=True)
def _amb_forces(x: np.ndarray, u: np.ndarray, mask: int, p: np.ndarray) -> tuple[float, float, float, float]:
    """AMB forces [Fxb, Fyb, Fxa, Fya] [N] of state ``x`` for the (already saturated) currents ``u`` [A]."""
    z = p[P_LA] if p[P_KD_ACT] != 0.0 else p[P_LS]
    return _amb(x[0], x[1], x[2], x[3], u[0], u[1], u[2], u[3], mask, p[P_KD], p[P_KEC], p[P_LB], z)


@njit(cache=True, inline="always")
def rhs_trig(x: np.ndarray, u: np.ndarray, mask: int, p: np.ndarray, cphi: float, sphi: float,
             dx: np.ndarray) -> None:
    """Write dx/dt of state ``x`` into ``dx`` for saturated currents ``u`` [A], support ``mask`` and the
    precomputed ``cphi = cos(x[PHI])``, ``sphi = sin(x[PHI])`` (the integrator rotates them between stages)."""
    lb = p[P_LB]
    z = p[P_LA] if p[P_KD_ACT] != 0.0 else p[P_LS]
    fbx_amb, fby_amb, fxa, fya = _amb(x[0], x[1], x[2], x[3], u[0], u[1], u[2], u[3], mask,
                                      p[P_KD], p[P_KEC], lb, z)
    w = x[OMEGA]
    if p[P_CATCHER] != 0.0:  # the conventional bearing (touchdown.py); x[8:13] = xr, yr, vxr, vyr, ω_r
        fcx, fcy, _fn, ft, _fe, _d, _dd, _vs = race_contact(
            x[0] - lb * x[3], x[1] + lb * x[2], x[4] - lb * x[7], x[5] + lb * x[6], x[8], x[9], x[10], x[11],
            x[12], w, p[P_CB_C], p[P_CB_RJ], p[P_CB_RR], p[P_CB_K], p[P_CB_E], p[P_CB_K15], p[P_CB_MU],
            p[P_CB_INV_V0])
        fxb = fcx + fbx_amb
        fyb = fcy + fby_amb
        d8 = x[10]
        d9 = x[11]
        d10 = (-fcx - p[P_CB_KH] * x[8] - p[P_CB_CH] * x[10]) * p[P_CB_INV_MR]
        d11 = (-fcy - p[P_CB_KH] * x[9] - p[P_CB_CH] * x[11]) * p[P_CB_INV_MR] - p[P_G]
        d12 = (-p[P_CB_RR] * ft - p[P_CB_TD] * math.tanh(x[12] * (1.0 / DRAG_SPEED))) * p[P_CB_INV_JR]
    else:
        (fx1, fx2, fx3, fx4, fy1, fy2, fy3, fy4,
         _px1, _px2, _px3, _px4, _py1, _py2, _py3, _py4) = edge_contacts(
            x[0] - lb * x[3], x[1] + lb * x[2], x[4] - lb * x[7], x[5] + lb * x[6], x[8], x[9], x[10], x[11],
            p[P_KC], p[P_K15], p[P_DB0], int(p[P_MODEL]), p[P_COS], p[P_SIN], p[P_COT])
        fxb = (fx1 + fx2) - (fx3 + fx4) + fbx_amb
        fyb = (fy2 + fy4) - (fy1 + fy3) + fby_amb
        mag = x[MAG]
        fmag = p[P_FM] * mag * mag
        ks = p[P_KS]
        d8 = x[10]
        d9 = x[11]
        # rail (B6): viscous + regularised Coulomb force against the MSP velocity (both 0 for the paper's rail,
        # then the subtraction of +-0.0 leaves every bit as it was)
        vp1 = x[10]
        vp2 = x[11]
        cr = p[P_RAIL_C]
        fr1 = cr * vp1
        fr2 = cr * vp2
        fc = p[P_RAIL_F]
        if fc != 0.0:
            iv0 = p[P_RAIL_INV_V0]
            fr1 += fc * math.tanh(vp1 * iv0)
            fr2 += fc * math.tanh(vp2 * iv0)
        d10 = (fmag - ks * x[8] - (fx1 + fx2) - fr1) * p[P_INV_MP]
        d11 = (fmag - ks * x[9] - (fx3 + fx4) - fr2) * p[P_INV_MP]
        target = 1.0 if (mask & MASK_MAGNET) else 0.0
        d12 = (target - mag) * p[P_INV_TAU]

    wdot = 0.0
    if (mask & MASK_SPIN_DOWN) and w > 0.0:
        wdot = -p[P_SPIN_RATE]
    mer = p[P_M_ER]
    w2 = w * w
    fux = -mer * (w2 * cphi + wdot * sphi)
    fuy = -mer * (w2 * sphi - wdot * cphi)

    la = p[P_LA]
    jz = p[P_JZ]
    dx[0] = x[4]
    dx[1] = x[5]
    dx[2] = x[6]
    dx[3] = x[7]
    dx[4] = (fxb + fxa + fux) * p[P_INV_M]
    dx[5] = (fyb + fya + fuy) * p[P_INV_M] - p[P_G]
    dx[6] = (lb * fyb - la * fya - jz * (w * x[7] + wdot * x[3])) * p[P_INV_J]
    dx[7] = (-lb * fxb + la * fxa + jz * (w * x[6] + wdot * x[2])) * p[P_INV_J]
    dx[8] = d8
    dx[9] = d9
    dx[10] = d10
    dx[11] = d11
    dx[MAG] = d12
    dx[PHI] = w
    dx[OMEGA] = wdot
    dx[TIME] = 1.0


@njit(cache=True)
def rhs(x: np.ndarray, u: np.ndarray, mask: int, p: np.ndarray, dx: np.ndarray) -> None:
    """Write dx/dt of state ``x`` into ``dx`` for saturated currents ``u`` [A] and support ``mask``."""
    rhs_trig(x, u, mask, p, math.cos(x[PHI]), math.sin(x[PHI]), dx)


@njit(cache=True)
def saturate(u: np.ndarray, p: np.ndarray, out: np.ndarray) -> None:
    """Clip the command currents to ±current_limit [A] into ``out``."""
    lim = p[P_ILIM]
    for i in range(4):
        v = u[i]
        out[i] = lim if v > lim else (-lim if v < -lim else v)


@njit(cache=True)
def rk4(x: np.ndarray, u: np.ndarray, dt: float, mask: int, p: np.ndarray, n_sub: int, work: np.ndarray,
        watch: int) -> bool:
    """Advance ``x`` in place over ``dt`` [s] with ``n_sub`` classical RK4 steps, ZOH currents ``u`` (saturated).

    ``watch`` >= 0: the closed laws of :func:`contact_watch` at the start (``& WATCH_LAWS``); after every substep
    they are compared with it, and at the first difference the integration stops and True is returned (``x`` is
    then partly integrated). ``watch`` < 0: no check; returns False.
    ``work`` is a (>= 5, N_STATE) scratch array (rows 0-4). Ω is clipped at >= 0 after every substep.
    Unbalance phase: cos/sin of φ are evaluated once per substep; at constant speed the stage angles
    φ + Ωh/2 and φ + Ωh are obtained by exact rotation formulas (equal to RK4's stage φ up to round-off); during a
    spin-down every stage evaluates cos/sin of its own stage angle.
    """
    h = dt / n_sub
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    tmp = work[4]
    n = x.shape[0]
    spin = (mask & MASK_SPIN_DOWN) != 0
    d = 0.5 * h * x[OMEGA]
    cd = math.cos(d)
    sd = math.sin(d)
    c2d = cd * cd - sd * sd
    s2d = 2.0 * sd * cd
    for _ in range(n_sub):
        c1 = math.cos(x[PHI])
        s1 = math.sin(x[PHI])
        rhs_trig(x, u, mask, p, c1, s1, k1)
        for i in range(n):
            tmp[i] = x[i] + 0.5 * h * k1[i]
        if spin:
            c2 = math.cos(tmp[PHI])
            s2 = math.sin(tmp[PHI])
        else:
            c2 = c1 * cd - s1 * sd
            s2 = s1 * cd + c1 * sd
        rhs_trig(tmp, u, mask, p, c2, s2, k2)
        for i in range(n):
            tmp[i] = x[i] + 0.5 * h * k2[i]
        if spin:
            c2 = math.cos(tmp[PHI])
            s2 = math.sin(tmp[PHI])
        rhs_trig(tmp, u, mask, p, c2, s2, k3)
        for i in range(n):
            tmp[i] = x[i] + h * k3[i]
        if spin:
            c4 = math.cos(tmp[PHI])
            s4 = math.sin(tmp[PHI])
        else:
            c4 = c1 * c2d - s1 * s2d
            s4 = s1 * c2d + c1 * s2d
        rhs_trig(tmp, u, mask, p, c4, s4, k4)
        for i in range(n):
            x[i] = x[i] + (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        if x[OMEGA] < 0.0:
            x[OMEGA] = 0.0
        if watch >= 0 and (contact_watch(x, p, 0.0)[0] & WATCH_LAWS) != watch:
            return True
    return False


@njit(cache=True)
def _all_finite(x: np.ndarray) -> bool:
    for i in range(x.shape[0]):
        if not np.isfinite(x[i]):
            return False
    return True


@njit(cache=True)
def max_penetration(x: np.ndarray, p: np.ndarray) -> float:
    """Largest penetration [m] among the contact laws that can carry force at state ``x`` (< 0: all open).

    The same geometry as :func:`.contacts.edge_contacts`: x laws ``ξ1, ξ2``; y laws ``±yb`` ("paper_strict":
    only while an x contact is closed), ``±yb + cot α min(ξ, 0)`` ("paper"); normals ``ξ cos α ± yb sin α``.
    """
    if p[P_CATCHER] != 0.0:
        return _race(x, p)[5]
    lb = p[P_LB]
    xb = x[0] - lb * x[3]
    yb = abs(x[1] + lb * x[2])
    db0 = p[P_DB0]
    xi = max(x[8] - xb - db0, x[9] + xb - db0)
    model = int(p[P_MODEL])
    if model == ANGLED:
        return xi * p[P_COS] + yb * p[P_SIN]
    if model == PAPER_STRICT:
        return max(xi, yb) if xi > 0.0 else xi
    return max(xi, yb + p[P_COT] * min(xi, 0.0))


# A contact law whose penetration changes slower than this [m/s] is in no impact: an engaged edge breathes with
# the 1X orbit at about 1e-5 m/s, and after a catch the journal's y contact mode (~12 kHz, barely damped) rings
# on the lower edges at a few mm/s for seconds, opening and closing them by nanometres; the catch's impacts are at
# 0.02-0.2 m/s. Faster ones get the event substeps (integrate_period).
EVENT_SPEED = 1.0e-2
WATCH_FAST = 1 << 20  # contact_watch pattern bit: some law moves at EVENT_SPEED or faster
WATCH_LAWS = WATCH_FAST - 1  # the bits of the closed laws


@njit(cache=True, inline="always")
def _edges(x: np.ndarray, p: np.ndarray) -> tuple[float, float, float, float, float, float]:
    """The NTZCB's contact coordinates at the journal b (the geometry of :func:`.contacts.edge_contacts`):
    ``(yb, vyb, xi1, xi2, d1, d2)``: the journal's vertical displacement [m] and velocity [m/s], each MSP's
    approach ``xi_i`` (MSP position minus the journal's, less the initial gap ``db0``) [m] and its rate [m/s]."""
    lb = p[P_LB]
    xb = x[0] - lb * x[3]
    vxb = x[4] - lb * x[7]
    db0 = p[P_DB0]
    return (x[1] + lb * x[2], x[5] + lb * x[6], x[8] - xb - db0, x[9] + xb - db0, x[10] - vxb, x[11] + vxb)


@njit(cache=True, inline="always")
def _wedge(xi1: float, d1: float, xi2: float, d2: float, cta: float) -> tuple[float, float, float, float]:
    """The "paper" model's sideways shift of each MSP's y laws while its x contact is open (``xi < 0``):
    ``cot(alpha) xi_i`` [m] and its rate ``cot(alpha) d_i`` [m/s] (docs/physics.md §7), 0 while closed."""
    r1 = cta * xi1 if xi1 < 0.0 else 0.0
    g1 = cta * d1 if xi1 < 0.0 else 0.0
    r2 = cta * xi2 if xi2 < 0.0 else 0.0
    g2 = cta * d2 if xi2 < 0.0 else 0.0
    return r1, g1, r2, g2


@njit(cache=True, inline="always")
def _watch_law(pen: float, rate: float, horizon: float, bit: int, pat: int, near: bool) -> tuple[int, bool]:
    """Pattern bit of one contact law (set: closed, pen > 0, and moving at >= EVENT_SPEED; WATCH_FAST: moving at
    that speed) and whether it is in an impact: closed and moving at that speed, or open and closing within
    ``horizon`` [s] at it."""
    if abs(rate) < EVENT_SPEED:
        return pat, near
    pat |= WATCH_FAST
    if pen > 0.0:
        return pat | bit, True
    return pat, near or pen + rate * horizon > 0.0


@njit(cache=True)
def contact_watch(x: np.ndarray, p: np.ndarray, horizon: float) -> tuple[int, bool]:
    """Which contact laws are closed at ``x`` and moving (a bit pattern) and whether one is in an impact: closed
    with its penetration changing, or open and closing within ``horizon`` [s] at the present rate, counting only
    laws whose penetration rate is at least EVENT_SPEED (the same geometry as :func:`.contacts.edge_contacts`;
    docs/physics.md §7)."""
    pat = 0
    near = False
    if p[P_CATCHER] != 0.0:
        c = _race(x, p)
        return _watch_law(c[5], c[6], horizon, 1, pat, near)
    yb, vyb, xi1, xi2, d1, d2 = _edges(x, p)
    model = int(p[P_MODEL])
    if model == ANGLED:
        ca = p[P_COS]
        sa = p[P_SIN]
        pat, near = _watch_law(xi1 * ca + yb * sa, d1 * ca + vyb * sa, horizon, 1, pat, near)
        pat, near = _watch_law(xi1 * ca - yb * sa, d1 * ca - vyb * sa, horizon, 2, pat, near)
        pat, near = _watch_law(xi2 * ca + yb * sa, d2 * ca + vyb * sa, horizon, 4, pat, near)
        pat, near = _watch_law(xi2 * ca - yb * sa, d2 * ca - vyb * sa, horizon, 8, pat, near)
        return pat, near
    pat, near = _watch_law(xi1, d1, horizon, 1, pat, near)
    pat, near = _watch_law(xi2, d2, horizon, 2, pat, near)
    if model == PAPER_STRICT:  # y laws gated by their MSP's x contact (whose switching the x bits watch)
        if xi1 > 0.0 or xi2 > 0.0:
            pat, near = _watch_law(yb, vyb, horizon, 4, pat, near)
            pat, near = _watch_law(-yb, -vyb, horizon, 8, pat, near)
        return pat, near
    r1, g1, r2, g2 = _wedge(xi1, d1, xi2, d2, p[P_COT])
    pat, near = _watch_law(yb + r1, vyb + g1, horizon, 4, pat, near)
    pat, near = _watch_law(-yb + r1, -vyb + g1, horizon, 8, pat, near)
    pat, near = _watch_law(yb + r2, vyb + g2, horizon, 16, pat, near)
    pat, near = _watch_law(-yb + r2, -vyb + g2, horizon, 32, pat, near)
    return pat, near


@njit(cache=True)
def _race(x: np.ndarray, p: np.ndarray) -> tuple[float, float, float, float, float, float, float, float]:
    """The conventional bearing's contact at state ``x`` (:func:`.touchdown.race_contact`)."""
    lb = p[P_LB]
    return race_contact(x[0] - lb * x[3], x[1] + lb * x[2], x[4] - lb * x[7], x[5] + lb * x[6], x[8], x[9], x[10],
                        x[11], x[12], x[OMEGA], p[P_CB_C], p[P_CB_RJ], p[P_CB_RR], p[P_CB_K], p[P_CB_E],
                        p[P_CB_K15], p[P_CB_MU], p[P_CB_INV_V0])


@njit(cache=True)
def contact_normals(x: np.ndarray, p: np.ndarray, out: np.ndarray) -> None:
    """Force of each contact on the journal [N] at ``x`` into ``out[:4]``: NTZCB edges 1..4, |(fx, fy)| of each;
    conventional bearing: the journal-race normal force in ``out[0]`` (``out[1:4]`` = 0)."""
    if p[P_CATCHER] != 0.0:
        out[0] = _race(x, p)[2]
        out[1] = 0.0
        out[2] = 0.0
        out[3] = 0.0
        return
    c = _contacts(x, p)
    for j in range(4):
        out[j] = math.sqrt(c[j] * c[j] + c[4 + j] * c[4 + j])


@njit(cache=True)
def race_detail(x: np.ndarray, p: np.ndarray, out: np.ndarray) -> None:
    """The conventional bearing's contact at ``x`` into ``out[:8]``: fx, fy, fn, ft, fe, δ, δ̇, v_s
    (:func:`.touchdown.race_contact`)."""
    r = _race(x, p)
    for j in range(8):
        out[j] = r[j]


@njit(cache=True, inline="always")
def _law_power(pen: float, rate: float, kc: float, k15: float) -> float:
    """Power [W] dissipated by the damping of one eq. (2) law: (F − Kc pen^(10/9)) · pen_rate >= 0."""
    if pen <= 0.0:
        return 0.0
    fe = kc * pen**EXP_FORCE
    f = fe * (1.0 + k15 * rate)
    if f < 0.0:
        f = 0.0
    return (f - fe) * rate


@njit(cache=True)
def contact_power(x: np.ndarray, p: np.ndarray) -> float:
    """Power [W] dissipated in the contacts at ``x``: contact damping of every law, plus the friction power
    ``−Ft · v_s`` of the conventional bearing (the rail's losses are not contact losses)."""
    if p[P_CATCHER] != 0.0:
        _fx, _fy, fn, ft, fe, _d, dd, vs = _race(x, p)
        return (fn - fe) * dd - ft * vs
    yb, vyb, xi1, xi2, d1, d2 = _edges(x, p)
    kc = p[P_KC]
    k15 = p[P_K15]
    model = int(p[P_MODEL])
    if model == ANGLED:
        ca = p[P_COS]
        sa = p[P_SIN]
        return (_law_power(xi1 * ca + yb * sa, d1 * ca + vyb * sa, kc, k15)
                + _law_power(xi1 * ca - yb * sa, d1 * ca - vyb * sa, kc, k15)
                + _law_power(xi2 * ca + yb * sa, d2 * ca + vyb * sa, kc, k15)
                + _law_power(xi2 * ca - yb * sa, d2 * ca - vyb * sa, kc, k15))
    out = 2.0 * (_law_power(xi1, d1, kc, k15) + _law_power(xi2, d2, kc, k15))  # two edges per MSP's x law
    if model == PAPER_STRICT:
        n_on = (1.0 if xi1 > 0.0 else 0.0) + (1.0 if xi2 > 0.0 else 0.0)
        return out + n_on * (_law_power(yb, vyb, kc, k15) + _law_power(-yb, -vyb, kc, k15))
    r1, g1, r2, g2 = _wedge(xi1, d1, xi2, d2, p[P_COT])
    return (out + _law_power(yb + r1, vyb + g1, kc, k15) + _law_power(-yb + r1, -vyb + g1, kc, k15)
            + _law_power(yb + r2, vyb + g2, kc, k15) + _law_power(-yb + r2, -vyb + g2, kc, k15))


@njit(cache=True)
def integrate_period(x0: np.ndarray, x: np.ndarray, u: np.ndarray, dt: float, mask: int, p: np.ndarray, n_sub: int,
                     n_event: int, work: np.ndarray, acc: np.ndarray) -> int:
    """Integrate one ZOH period from ``x0`` into ``x`` (equal to ``x0`` on entry) with ``n_sub`` RK4 substeps, or
    with ``n_event`` substeps while contacts open or close (docs/physics.md §7).

    Event substeps are used when :func:`contact_watch` sees an impact (a closed contact law whose penetration
    changes at EVENT_SPEED or faster, or an open one closing within two periods at that speed), or when the
    pattern of closed laws after a substep of the ``n_sub`` integration differs from the one at the start (the
    period is then integrated again from ``x0``). Otherwise (the engaged and levitated steady states) it is the
    plain ``n_sub`` RK4 of :func:`rk4`.
    ``work``: (>= 6, N_STATE) scratch. ``acc`` (the ``WS_PEAK`` row): ``acc[:4]``, in an event period, the
    largest force of each contact [N] (:func:`contact_normals`) over its start and its substeps (untouched
    otherwise); ``acc[4]`` the energy dissipated in the contacts so far [J] (:func:`contact_power`, trapezoidal
    rule over the substeps of an event period, over the period otherwise), ``acc[5]`` the power at the state
    [W], valid if ``acc[6]`` is 1. Returns the substeps used.
    """
    p0 = acc[5] if acc[6] != 0.0 else contact_power(x0, p)
    pat0, near = contact_watch(x0, p, 2.0 * dt)
    if n_event <= n_sub or not near:
        fast = (pat0 & WATCH_FAST) != 0
        # every substep is watched when a law moves fast, and always for the conventional bearing, whose journal
        # can bounce within one period from a slow start (the race rings on its housing at ~1.6 kHz); the NTZCB's
        # engaged steady state (all laws slow) is checked at the period's end only, so it costs what it did
        watched = n_event > n_sub and (fast or p[P_CATCHER] != 0.0)
        redo = rk4(x, u, dt, mask, p, n_sub, work, pat0 & WATCH_LAWS if watched else -1)
        pat1 = pat0
        if n_event > n_sub and not redo:
            pat1 = contact_watch(x, p, 0.0)[0]
            redo = (pat1 & WATCH_LAWS) != (pat0 & WATCH_LAWS)
        if not redo:
            # contact damping of laws all slower than EVENT_SPEED at both ends (the steady states, the ringing after
            # a catch) is not integrated: 1.5 κ Fe v², at most ~1e-3 W (66 N, 10 mm/s), ~1e-6 W for the ringing
            # y edges (4 N, a few mm/s); the conventional bearing's friction always is
            slow = not fast and (pat1 & WATCH_FAST) == 0 and p[P_CATCHER] == 0.0
            p1 = 0.0 if slow else contact_power(x, p)
            acc[4] += 0.5 * dt * (p0 + p1)
            acc[5] = p1
            acc[6] = 1.0
            return n_sub
        for i in range(x.shape[0]):
            x[i] = x0[i]
    h = dt / n_event
    f = work[5]
    contact_normals(x, p, acc)
    e = acc[4]
    for _ in range(n_event):
        rk4(x, u, h, mask, p, 1, work, -1)
        contact_normals(x, p, f)
        for j in range(4):
            if f[j] > acc[j]:
                acc[j] = f[j]
        p1 = contact_power(x, p)
        e += 0.5 * h * (p0 + p1)
        p0 = p1
    acc[4] = e
    acc[5] = p0
    acc[6] = 1.0
    return n_event


@njit(cache=True)
def step(state: np.ndarray, u: np.ndarray, dt: float, support_mask: int, p: np.ndarray, n_sub: int,
         n_event: int) -> np.ndarray:
    """Pure stepping function: the state after one ZOH period ``dt`` with command ``u`` [A] (clipped here), with
    ``n_sub`` substeps and ``n_event`` while contacts switch (:func:`integrate_period`).

    Returns a new array; ``state`` is not modified. No input check (see ``PlantSim.advance``).
    """
    x = state.copy()
    us = np.empty(4)
    saturate(u, p, us)
    work = np.empty((6, x.shape[0]))
    acc = np.zeros(8)
    integrate_period(state, x, us, dt, support_mask, p, n_sub, n_event, work, acc)
    return x


# integer work array of advance_kernel
IW_K = 0  # step index k
IW_MASK = 1  # support mask
IW_NSUB = 2  # substeps per period
IW_NEVENT = 3  # substeps per period while contacts open or close (integrate_period)
IW_USED = 4  # substeps the last period used
N_IW = 5

# rows of the float workspace of advance_kernel (shape (WS_BUF + d + 1, N_STATE))
WS_X = 0  # the state
WS_STAGES = 1  # rows 1..6: RK4 stages and scratch
WS_NEW = 7  # the state being integrated
WS_CMD = 8  # [:4] the saturated command applied over the last period; [WS_DT_COL] = dt [s]
WS_DT_COL = N_STATE - 1
# [:4] largest contact forces over the last period if it was an event period [N] (IW_USED); [4] energy dissipated
# in the contacts [J]; [5] contact power at the state [W], valid if [6] == 1 (integrate_period)
WS_PEAK = 9
WS_BUF = 10  # rows WS_BUF..: delay ring buffer (first 4 columns)


def new_workspace(x0: np.ndarray, u0: np.ndarray, delay_samples: int, dt: float) -> np.ndarray:
    """Workspace of :func:`advance_kernel`: state ``x0``, ring buffer of d + 1 rows filled with ``u0``, dt."""
    ws = np.zeros((WS_BUF + delay_samples + 1, N_STATE))
    ws[WS_X] = x0
    ws[WS_BUF:, :4] = u0
    ws[WS_CMD, :4] = u0
    ws[WS_CMD, WS_DT_COL] = dt
    return ws


@njit(cache=True)
def advance_kernel(ws: np.ndarray, u: np.ndarray, iw: np.ndarray, p: np.ndarray) -> int:
    """One control period for ``PlantSim`` (workspace layout ``WS_*``): check ``u``, push it into the delay
    ring, apply (saturated) the command pushed d calls earlier, integrate a copy of the state and commit it.

    Returns 1 (``u`` not finite: nothing changed), 2 (the integrated state is not finite: state and k
    unchanged), else the committed step's warnings (``iw[IW_K]`` incremented): 0, or the bits
    ``ADV_ABSURD_COMMAND`` (an entry of ``u`` beyond ``p[P_I_ABSURD]``) and ``ADV_PENETRATION`` (a contact of
    the new state penetrates more than ``p[P_PEN_MAX]``).
    """
    flags = 0
    for i in range(4):
        if not np.isfinite(u[i]):
            return ADV_BAD_COMMAND
        if abs(u[i]) > p[P_I_ABSURD]:
            flags = ADV_ABSURD_COMMAND
    k = iw[IW_K]
    nb = ws.shape[0] - WS_BUF
    row = WS_BUF + k % nb
    for i in range(4):
        ws[row, i] = u[i]
    ua = ws[WS_CMD, :4]
    saturate(ws[WS_BUF + (k + 1) % nb, :4], p, ua)
    x = ws[WS_X]
    xn = ws[WS_NEW]
    for i in range(x.shape[0]):
        xn[i] = x[i]
    iw[IW_USED] = integrate_period(x, xn, ua, ws[WS_CMD, WS_DT_COL], iw[IW_MASK], p, iw[IW_NSUB], iw[IW_NEVENT],
                                   ws[WS_STAGES:WS_STAGES + 6], ws[WS_PEAK])
    if not _all_finite(xn):
        return ADV_DIVERGED
    for i in range(x.shape[0]):
        x[i] = xn[i]
    iw[IW_K] = k + 1
    if max_penetration(x, p) > p[P_PEN_MAX]:
        flags |= ADV_PENETRATION
    return flags


@njit(cache=True)
def eval_outputs(x: np.ndarray, u: np.ndarray, mask: int, p: np.ndarray, out: np.ndarray) -> None:
    """Fill ``out`` (N_OUT) with the contact, magnet and AMB forces at state ``x`` for saturated currents ``u``."""
    fa = _amb_forces(x, u, mask, p)
    for j in range(4):
        out[O_AMB + j] = fa[j]
    if p[P_CATCHER] != 0.0:  # conventional bearing: entry 0 = the journal-race contact, force on the journal
        for j in range(18):
            out[j] = 0.0
        r = _race(x, p)
        out[O_FX] = r[0]
        out[O_FY] = r[1]
        out[O_PX] = r[5]
        out[O_PY] = r[5]
        out[O_FXB] = r[0]
        out[O_FYB] = r[1]
    else:
        c = _contacts(x, p)
        for j in range(16):
            out[j] = c[j]
        fm = p[P_FM] * x[MAG] * x[MAG]
        out[O_FMAG] = fm
        out[O_FMAG + 1] = fm
        out[O_FXB] = (c[0] + c[1]) - (c[2] + c[3])
        out[O_FYB] = (c[5] + c[7]) - (c[4] + c[6])
    la = p[P_LA]
    out[O_XA] = x[0] + la * x[3]
    out[O_YA] = x[1] - la * x[2]


@njit(cache=True)
def measure(x: np.ndarray, p: np.ndarray, out: np.ndarray) -> None:
    """True displacements ``[xb, yb, xs, ys]`` [m] of state ``x`` at the sensor stations b and s into ``out``."""
    lb = p[P_LB]
    ls = p[P_LS]
    out[0] = x[0] - lb * x[3]
    out[1] = x[1] + lb * x[2]
    out[2] = x[0] + ls * x[3]
    out[3] = x[1] - ls * x[2]
