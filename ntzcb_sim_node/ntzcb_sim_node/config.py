"""The one parameter schema of ntzcb-sil: names, types, defaults, descriptions, and validation.

Every parameter has a dotted name (``rotor.speed_rpm``, ``controller.rate_hz``, ...). The same names are
ROS parameters of the nodes (nested YAML in ``--params-file`` files, ``-p rotor.speed_rpm:=10000``),
keys of ``ntzcb-sil run --set KEY=VALUE`` and entries of the scenario files. Physical groups
(``rotor``, ``amb``, ``ntzcb``, ``sensor``) are the fields of :mod:`ntzcb_sim_node.params`; ``controller``
is :class:`amb_controller_node.pid.PidParams` plus node options; ``sim`` and ``failure`` are defined here.

:func:`validate` is the single place where a flat ``{name: value}`` mapping becomes a checked
:class:`RunConfig`; every error is a :class:`ConfigError` naming the source, key, value and bound.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field, fields
from typing import Any

from .params import (
    AmbParams,
    NtzcbParams,
    ParameterError,
    PlantParams,
    RotorParams,
    SensorParams,
    in_range,
    one_of,
    positive,
)

Value = bool | int | float | str | list[str] | list[float]

TIME_MODES = ("lockstep", "realtime", "free")
SUPPORTS = ("levitated", "ntzcb")


class ConfigError(ValueError):
    """A configuration value is unknown, mistyped or out of range."""

    def __init__(self, key: str, value: object, bound: str, source: str = "") -> None:
        where = f"{source}: " if source else ""
        super().__init__(f"{where}parameter '{key}' = {value!r}: {bound}")
        self.key, self.value, self.bound, self.source = key, value, bound, source


@dataclass(frozen=True)
class SimParams:
    """How the plant node runs the loop."""

    time_mode: str = "lockstep"  # lockstep | realtime | free
    delay_samples: int = 0  # extra samples between a sensor sample and the command acting on the plant
    duration: float = 0.5  # simulated seconds to run (0 = until stopped)
    initial_support: str = "levitated"  # levitated | ntzcb
    command_timeout: float = 2.0  # lockstep: wall seconds to wait for a command before reacting [s]
    # free: samples without a newer command before the controller is presumed dead. 40 samples (2 ms at 20 kHz)
    # is about one time constant of the open-loop AMB instability (sqrt(Kd / mr) ~ 540 1/s at the paper's values):
    # held much longer, the rotor touches down before the catcher could be handed the left end.
    max_command_age: int = 40
    state_decimation: int = 20  # publish /plant/state every N control periods
    clock_decimation: int = 20  # publish /clock every N control periods (default: every 1 ms at 20 kHz)
    substeps: int = 0  # integrator substeps per control period (0 = automatic)
    wait_for_injector: bool = True  # lockstep: do not start before the failure injector armed its schedule
    wait_for_recorder: bool = False  # do not start before a recorder reported all its topics matched
    start_timeout: float = 30.0  # wall seconds to wait for the controller (and injector) at start [s]
    min_subscribers: int = 1  # lockstep: sensor subscribers (controller, recorder, ...) to wait for at start
    spin_down_after_failure: bool = False  # apply rotor.spin_down_rate after a left-AMB failure
    record_tap: bool = False  # publish the loop messages in batches on /plant/tap for a recorder (tap.py)
    tap_batch: int = 2000  # samples per /plant/tap batch (also sent at the end of the run, and 10x a second)

    def __post_init__(self) -> None:
        one_of("sim.time_mode", self.time_mode, TIME_MODES)
        _int_range("sim.delay_samples", self.delay_samples, 0, 16)
        in_range("sim.duration", self.duration, 0.0, 1.0e6)
        one_of("sim.initial_support", self.initial_support, SUPPORTS)
        positive("sim.command_timeout", self.command_timeout)
        _int_range("sim.max_command_age", self.max_command_age, 1, 10**9)
        _int_range("sim.state_decimation", self.state_decimation, 1, 10**6)
        _int_range("sim.clock_decimation", self.clock_decimation, 1, 10**6)
        _int_range("sim.substeps", self.substeps, 0, 10000)
        positive("sim.start_timeout", self.start_timeout)
        _int_range("sim.min_subscribers", self.min_subscribers, 0, 64)
        _int_range("sim.tap_batch", self.tap_batch, 1, 100000)


@dataclass(frozen=True)
class ControllerOptions:
    """Controller node options beyond the PID law."""

    force: bool = False  # start even if the closed loop is predicted unstable at this rate/delay
    gravity_feedforward: bool = True  # add the static bias currents (weight share) as offsets


@dataclass(frozen=True)
class FailureParams:
    """Scheduled failures. ``time`` < 0 means no single scheduled failure; the ``schedule_*`` arrays add more."""

    time: float = -1.0  # simulation time of the scenario's failure [s]
    kind: str = "left_amb_failure"
    target: str = ""
    duration: float = 0.0  # 0 = permanent [s]
    value: float = 0.0
    schedule_kinds: list[str] = field(default_factory=list)
    schedule_times: list[float] = field(default_factory=list)
    schedule_targets: list[str] = field(default_factory=list)
    schedule_durations: list[float] = field(default_factory=list)
    schedule_values: list[float] = field(default_factory=list)


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: dotted name, default, description, whether it may change at run time."""

    name: str
    default: Value
    description: str
    read_only: bool = True


DESCRIPTIONS: dict[str, str] = {
    "rotor.mass": "rotor mass mr [kg]",
    "rotor.inertia_transverse": "transverse moment of inertia J about the mass centre [kg m^2]",
    "rotor.inertia_polar": "polar moment of inertia Jz [kg m^2]",
    "rotor.unbalance": "static unbalance eccentricity er [m]",
    "rotor.lb": "mass centre to the catcher bearing b [m]",
    "rotor.ls": "mass centre to the right sensor s [m]",
    "rotor.la": "mass centre to the right AMB a [m]",
    "rotor.gravity": "gravity g along -y [m/s^2]",
    "rotor.speed_rpm": "rotor speed [rev/min]",
    "rotor.spin_down_rate": "angular deceleration once spin-down is active [rad/s^2]",
    "amb.kd": "AMB negative position stiffness Kd [N/m]",
    "amb.kec": "AMB current stiffness Kec [N/A]",
    "amb.current_limit": "coil control-current saturation [A]",
    "amb.kd_on": "where -Kd acts: sensor (eq. 4 exactly) | actuator",
    "amb.air_gap": "AMB radial air gap; exceeding it is a touchdown [m]",
    "ntzcb.msp_mass": "moveable supporting pedestal mass mp [kg]",
    "ntzcb.spring_stiffness": "MSP spring stiffness ks [N/m]",
    "ntzcb.contact_length": "Hertz line contact length Lc [m]",
    "ntzcb.kc_coefficient": "Kc = coefficient * Lc^(8/9) [N/m^(10/9)]",
    "ntzcb.kappa": "contact damping coefficient kappa [s/m]",
    "ntzcb.clearance": "MSP-to-race gap delta_b0 of the free spring [m]",
    "ntzcb.magnet_gap": "electromagnet gap delta_d0 [m]",
    "ntzcb.coil_turns": "electromagnet turns N",
    "ntzcb.coil_current": "electromagnet excitation current [A]",
    "ntzcb.pole_area": "magnetic pole area S [m^2]",
    "ntzcb.saturation_flux": "material saturation induction [T]",
    "ntzcb.coil_time_constant": "electromagnet coil L/R time constant [s]",
    "ntzcb.contact_model": "edge contact model: paper | paper_strict | angled",
    "ntzcb.edge_angle_deg": "edge normal angle from x (angled model) [deg]",
    "ntzcb.max_penetration": "largest contact penetration of the model; beyond it the run stops [m]",
    "sensor.gain": "eddy-current sensor calibration factor [-]",
    "sensor.noise_std": "sensor white noise std per sample [m]",
    "sensor.seed": "sensor noise seed",
    "sensor.runout": "synchronous runout amplitude [m]",
    "sensor.runout_phase_deg": "runout phase [deg]",
    "controller.kp": "proportional gain kP [-]",
    "controller.ki": "integral gain kI [1/s]",
    "controller.kd": "derivative gain kD [s]",
    "controller.tau_d": "derivative filter time constant tauD [s]",
    "controller.sensor_gain": "sensor gain of the control chain [V/m]",
    "controller.amplifier_gain": "amplifier transconductance [A/V]",
    "controller.current_limit": "commanded current limit [A]",
    "controller.rate_hz": "control rate (the plant steps at this rate) [Hz]",
    "controller.force": "start even when the loop is predicted unstable",
    "controller.gravity_feedforward": "add static bias currents as offsets",
    "sim.time_mode": "lockstep | realtime | free",
    "sim.delay_samples": "extra samples of computation delay",
    "sim.duration": "simulated seconds to run (0 = until stopped) [s]",
    "sim.initial_support": "support at t = 0: levitated | ntzcb",
    "sim.command_timeout": "lockstep wait for a command before reacting [wall s]",
    "sim.max_command_age": "free-running: samples without a newer command before the controller is presumed dead",
    "sim.state_decimation": "publish /plant/state every N periods",
    "sim.clock_decimation": "publish /clock every N periods",
    "sim.substeps": "integrator substeps per period (0 = automatic)",
    "sim.wait_for_injector": "lockstep: wait for the failure injector's armed schedule",
    "sim.wait_for_recorder": "do not start before a recorder reports recorder_ready on /events",
    "sim.start_timeout": "wait for the peers at start [wall s]",
    "sim.min_subscribers": "lockstep: sensor subscribers to wait for before the first sample",
    "sim.spin_down_after_failure": "apply rotor.spin_down_rate after a left-AMB failure",
    "sim.record_tap": "publish the loop messages in batches on /plant/tap for a recorder",
    "sim.tap_batch": "samples per /plant/tap batch",
    "failure.time": "simulation time of the scenario failure (< 0: none) [s]",
    "failure.kind": "kind of the scenario failure",
    "failure.target": "target of the scenario failure",
    "failure.duration": "duration of the scenario failure (0 = permanent) [s]",
    "failure.value": "kind-specific value of the scenario failure",
    "failure.schedule_kinds": "additional scheduled failures: kinds",
    "failure.schedule_times": "additional scheduled failures: times [s]",
    "failure.schedule_targets": "additional scheduled failures: targets",
    "failure.schedule_durations": "additional scheduled failures: durations [s]",
    "failure.schedule_values": "additional scheduled failures: values",
}

# Parameters that may be changed while a node runs (controller gains are tunable live).
RUNTIME_TUNABLE = frozenset({"controller.kp", "controller.ki", "controller.kd", "controller.tau_d"})


def _pid_params_cls() -> type:
    from amb_controller_node.pid import PidParams

    return PidParams


def _groups() -> dict[str, type]:
    return {
        "rotor": RotorParams,
        "amb": AmbParams,
        "ntzcb": NtzcbParams,
        "sensor": SensorParams,
        "controller": _pid_params_cls(),
        "controller_options": ControllerOptions,
        "sim": SimParams,
        "failure": FailureParams,
    }


def _prefix(group: str) -> str:
    return "controller" if group == "controller_options" else group


def _specs() -> dict[str, ParamSpec]:
    out: dict[str, ParamSpec] = {}
    for group, cls in _groups().items():
        for f in fields(cls):
            name = f"{_prefix(group)}.{f.name}"
            if f.default is not MISSING:
                default = f.default
            elif f.default_factory is not MISSING:
                default = f.default_factory()
            else:  # pragma: no cover - every field has a default
                raise RuntimeError(name)
            out[name] = ParamSpec(name, default, DESCRIPTIONS.get(name, name), name not in RUNTIME_TUNABLE)
    return out


_SPECS: dict[str, ParamSpec] | None = None


def specs() -> dict[str, ParamSpec]:
    """All parameters by dotted name."""
    global _SPECS
    if _SPECS is None:
        _SPECS = _specs()
    return _SPECS


def defaults() -> dict[str, Value]:
    """Flat default values of every parameter."""
    return {k: s.default for k, s in specs().items()}


def _int_range(name: str, value: object, lo: int, hi: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ParameterError(name, value, f"integer in [{lo}, {hi}]")


def coerce(key: str, value: object, source: str = "") -> Value:
    """Check ``value`` against the type of ``key``'s default; ints are accepted for floats."""
    spec = specs().get(key)
    if spec is None:
        raise ConfigError(key, value, f"unknown parameter (known groups: {sorted({k.split('.')[0] for k in specs()})})",
                          source)
    d = spec.default
    if isinstance(d, bool):
        if not isinstance(value, bool):
            raise ConfigError(key, value, "must be a boolean (true/false)", source)
        return value
    if isinstance(d, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(key, value, "must be an integer", source)
        return value
    if isinstance(d, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(key, value, "must be a number", source)
        if not math.isfinite(float(value)):
            raise ConfigError(key, value, "must be finite (not NaN/inf)", source)
        return float(value)
    if isinstance(d, str):
        if not isinstance(value, str):
            raise ConfigError(key, value, "must be a string", source)
        return value
    if isinstance(d, list):
        if not isinstance(value, list):
            raise ConfigError(key, value, "must be a list", source)
        elem_is_str = key.endswith(("kinds", "targets"))
        out: list[Any] = []
        for v in value:
            if elem_is_str and not isinstance(v, str):
                raise ConfigError(key, value, "must be a list of strings", source)
            if not elem_is_str:
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
                    raise ConfigError(key, value, "must be a list of finite numbers", source)
                v = float(v)
            out.append(v)
        return out
    raise ConfigError(key, value, "unsupported type", source)  # pragma: no cover


@dataclass(frozen=True)
class RunConfig:
    """A complete, validated configuration of one run."""

    plant: PlantParams
    pid: Any  # amb_controller_node.pid.PidParams
    controller: ControllerOptions
    sim: SimParams
    failure: FailureParams
    flat: dict[str, Value]

    def failures(self) -> list[dict[str, Any]]:
        """The scheduled failures as ``{kind, time, target, duration, value}`` sorted by time."""
        f = self.failure
        items: list[dict[str, Any]] = []
        if f.time >= 0.0:
            items.append({"kind": f.kind, "time": f.time, "target": f.target, "duration": f.duration,
                          "value": f.value})
        for i, kind in enumerate(f.schedule_kinds):
            items.append({"kind": kind, "time": f.schedule_times[i], "target": f.schedule_targets[i],
                          "duration": f.schedule_durations[i], "value": f.schedule_values[i]})
        return sorted(items, key=lambda e: e["time"])


def _build(group: str, cls: type, flat: dict[str, Value], source: str) -> Any:
    prefix = _prefix(group)
    kwargs = {f.name: flat[f"{prefix}.{f.name}"] for f in fields(cls)}
    try:
        return cls(**kwargs)
    except ParameterError as e:
        key = f"{prefix}.{e.name.split('.')[-1]}"
        raise ConfigError(key, e.value, e.bound, source) from None


def validate(values: Mapping[str, object], source: str = "") -> RunConfig:
    """Merge ``values`` over the defaults, check every key, type and bound; return the :class:`RunConfig`."""
    flat = defaults()
    for k, v in values.items():
        flat[k] = coerce(k, v, source)
    built = {g: _build(g, cls, flat, source) for g, cls in _groups().items()}
    fail: FailureParams = built["failure"]
    n = len(fail.schedule_kinds)
    for name in ("schedule_times", "schedule_targets", "schedule_durations", "schedule_values"):
        if len(getattr(fail, name)) != n:
            raise ConfigError(f"failure.{name}", getattr(fail, name),
                              f"must have the same length as failure.schedule_kinds ({n})", source)
    from .faults import check_failure

    for ev in RunConfig(PlantParams(), None, ControllerOptions(), SimParams(), fail, flat).failures():
        reason = check_failure(ev["kind"], ev["target"], ev["duration"], ev["value"])
        if reason:
            raise ConfigError("failure.kind" if ev["time"] == fail.time else "failure.schedule_kinds",
                              ev["kind"], reason, source)
        if ev["time"] < 0.0:
            raise ConfigError("failure.schedule_times", ev["time"], ">= 0", source)
    ntz: NtzcbParams = built["ntzcb"]
    if ntz.spring_stiffness * ntz.clearance >= ntz.magnet_force:
        raise ConfigError("ntzcb.spring_stiffness", ntz.spring_stiffness,
                          f"spring preload ks * ntzcb.clearance = {ntz.spring_stiffness * ntz.clearance:.4g} N must be "
                          f"< the electromagnet force Fm = {ntz.magnet_force:.4g} N (ntzcb.coil_turns, coil_current, "
                          "pole_area, magnet_gap): else the MSPs never reach the race", source)
    plant = PlantParams(built["rotor"], built["amb"], built["ntzcb"], built["sensor"])
    return RunConfig(plant, built["controller"], built["controller_options"], built["sim"], fail, flat)


def nested(flat: dict[str, Value]) -> dict[str, Any]:
    """``{"a.b": 1}`` -> ``{"a": {"b": 1}}`` (the layout of ROS parameter files)."""
    out: dict[str, Any] = {}
    for key, value in flat.items():
        node = out
        *parents, leaf = key.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = value
    return out


def flatten(tree: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Inverse of :func:`nested`."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten(value, name + "."))
        else:
            out[name] = value
    return out
