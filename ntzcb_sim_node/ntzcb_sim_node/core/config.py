"""The parameter schema machinery and the plant's parameter groups: names, types, defaults, validation.

Every parameter has a dotted name (``rotor.speed_rpm``, ``controller.rate_hz``, ...). The same names are
ROS parameters of the nodes (nested YAML in ``--params-file`` files, ``-p rotor.speed_rpm:=10000``),
keys of ``ntzcb-sil run --set KEY=VALUE`` and entries of the scenario files.

A :class:`Schema` is a list of groups (a dotted prefix and the frozen dataclass whose fields are the
parameters) plus cross-checks. This module defines :data:`PLANT_SCHEMA`: the physical groups (``rotor``,
``amb``, ``ntzcb``, ``sensor``: the fields of :mod:`ntzcb_sim_node.core.params`), ``sim``, ``failure`` and
the controller values the plant needs, the sample rate ``controller.rate_hz`` (the plant samples its
sensors and steps at it) and the test excitation ``controller.excite_*`` (:mod:`.excitation`: the plant adds
it to its published reading with ``controller.excite_at = plant``). The controller package extends this
schema with its own groups (:mod:`amb_controller_node.core.config`); names of groups owned by a package
above are *foreign* to a lower schema: a params file may carry them, the lower node leaves them to their owner.

:meth:`Schema.validate` is the single place where a flat ``{name: value}`` mapping becomes checked
group objects; every error is a :class:`ConfigError` naming the source, key, value and bound.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import MISSING, dataclass, field, fields
from typing import Any

from ntzcb_sim_node.core.excitation import ExcitationParams, check_nyquist
from ntzcb_sim_node.core.params import (
    AmbParams,
    CatcherParams,
    ConventionalCbParams,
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
RUN_ID = re.compile(r"[A-Za-z0-9_-]{0,32}")


class _NoValue:
    def __repr__(self) -> str:
        return "(no value)"


class ConfigError(ValueError):
    """A configuration value is unknown, mistyped or out of range.

    The message reads ``SOURCE: parameter 'KEY' = VALUE: BOUND`` (``option`` for a command-line option,
    ``--duration``; ``has no value`` when ``value`` is :data:`NO_VALUE`), ``BOUND`` saying what the value
    must be (``must be in [0.0, 200000.0]``).
    """

    NO_VALUE: object = _NoValue()

    def __init__(self, key: str, value: object, bound: str, source: str = "") -> None:
        where = f"{source}: " if source else ""
        what = "option" if key.startswith("-") else "parameter"
        given = " has no value" if value is ConfigError.NO_VALUE else f" = {value!r}"
        super().__init__(f"{where}{what} '{key}'{given}: {bound}")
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
    # factor of the substeps while a contact opens or closes (kernel.integrate_period); 1 = fixed substeps
    event_substeps: int = 32
    # /plant/contacts (ContactState) at every sample from each failure event until event_window seconds after
    # it; contacts_always: at every sample of the run
    event_window: float = 0.2
    contacts_always: bool = False
    wait_for_injector: bool = True  # lockstep: do not start before the failure injector armed its schedule
    wait_for_recorder: bool = False  # do not start before a recorder reported all its topics matched
    start_timeout: float = 30.0  # wall seconds to wait for the controller (and injector) at start [s]
    # The plant's first sample comes no earlier than this after its start, so that another graph already in
    # the ROS domain is discovered (0.1-3 s on localhost) and the run refused (ntzcb_sim_node/ros/foreign.py);
    # ntzcb-sil run sets 0 in a domain reserved for the run (empty when reserved) [wall s].
    discovery_wait: float = 1.0
    min_subscribers: int = 1  # lockstep: sensor subscribers (controller, recorder, ...) to wait for at start
    spin_down_after_failure: bool = False  # apply rotor.spin_down_rate after a left-AMB failure
    # realtime: sleep only to this long before a period's deadline, then spin (busy-wait) to it
    # (core/pacing.py: time.sleep overshoots by ~65-100 µs here, p99 up to ~390 µs) [wall s]
    spin_margin: float = 0.5e-3
    record_tap: bool = False  # publish the loop messages in batches on /plant/tap for a recorder (tap.py)
    tap_batch: int = 2000  # samples per /plant/tap batch (also sent at the end of the run, and 10x a second)
    # The run's identity, carried in header.frame_id of every loop message and event: a node takes only the
    # messages of its own run (ntzcb_sim_node/ros/foreign.py). "" for nodes started by hand; ntzcb-sil run
    # draws a random one per run.
    run_id: str = ""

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
        _int_range("sim.event_substeps", self.event_substeps, 1, 1000)
        in_range("sim.event_window", self.event_window, 0.0, 1.0e6)
        positive("sim.start_timeout", self.start_timeout)
        in_range("sim.discovery_wait", self.discovery_wait, 0.0, 60.0)
        _int_range("sim.min_subscribers", self.min_subscribers, 0, 64)
        _int_range("sim.tap_batch", self.tap_batch, 1, 100000)
        in_range("sim.spin_margin", self.spin_margin, 0.0, 1.0)
        if not isinstance(self.run_id, str) or not RUN_ID.fullmatch(self.run_id):
            raise ParameterError("sim.run_id", self.run_id, "'' or 1 to 32 letters, digits, '-' or '_'")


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
    "ntzcb.rail_damping": "viscous damping of each MSP on its guide rail (0 = the paper's rail) [N s/m]",
    "ntzcb.rail_friction": "Coulomb friction force of each MSP on its rail, F tanh(v/v0) (0 = none) [N]",
    "ntzcb.rail_friction_speed": "regularisation speed v0 of the rail's Coulomb friction [m/s]",
    "catcher.kind": "catcher bearing at the left end: ntzcb (the paper's) | conventional (a clearance bearing)",
    "conventional_cb.clearance": "radial clearance between journal and inner race [m]",
    "conventional_cb.journal_radius": "journal radius at the catcher bearing [m]",
    "conventional_cb.contact_stiffness": "journal-race Hertz stiffness K of F = K d^e (1 + 1.5 kappa d') [N/m^e]",
    "conventional_cb.contact_exponent": "journal-race Hertz exponent e (10/9 line, 1.5 point contact) [-]",
    "conventional_cb.contact_damping": "journal-race contact damping kappa [s/m]",
    "conventional_cb.friction": "journal-race Coulomb friction coefficient [-]",
    "conventional_cb.friction_speed": "regularisation slip speed v0 of the friction, tanh(v/v0) [m/s]",
    "conventional_cb.race_inertia": "inner race polar moment of inertia [kg m^2]",
    "conventional_cb.drag_torque": "bearing drag torque on the inner race [N m]",
    "conventional_cb.bearing_mass": "mass of the bearing moving on its housing support [kg]",
    "conventional_cb.housing_stiffness": "radial stiffness of the bearing housing support [N/m]",
    "conventional_cb.housing_damping": "radial damping of the bearing housing support [N s/m]",
    "conventional_cb.max_penetration": "largest journal-race penetration of the model; beyond it the run stops [m]",
    "sensor.gain": "eddy-current sensor calibration factor [-]",
    "sensor.noise_std": "sensor white noise std per sample [m]",
    "sensor.seed": "sensor noise seed",
    "sensor.runout": "synchronous runout amplitude [m]",
    "sensor.runout_phase_deg": "runout phase [deg]",
    "controller.rate_hz": "control rate (the plant samples and steps at this rate) [Hz]",
    "sim.time_mode": "lockstep | realtime | free",
    "sim.delay_samples": "extra samples of computation delay",
    "sim.duration": "simulated seconds to run (0 = until stopped) [s]",
    "sim.initial_support": "support at t = 0: levitated | ntzcb",
    "sim.command_timeout": "lockstep wait for a command before reacting [wall s]",
    "sim.max_command_age": "free-running: samples without a newer command before the controller is presumed dead",
    "sim.state_decimation": "publish /plant/state every N periods",
    "sim.clock_decimation": "publish /clock every N periods",
    "sim.substeps": "integrator substeps per period (0 = automatic)",
    "sim.event_substeps": "substeps factor while a contact opens or closes (1 = fixed substeps)",
    "sim.event_window": "publish /plant/contacts at every sample until this long after each failure event [s]",
    "sim.contacts_always": "publish /plant/contacts at every sample of the run",
    "sim.wait_for_injector": "lockstep: wait for the failure injector's armed schedule",
    "sim.wait_for_recorder": "do not start before a recorder reports recorder_ready on /events",
    "sim.start_timeout": "wait for the peers at start [wall s]",
    "sim.discovery_wait": "the first sample no earlier than this after the plant's start: others in the domain found "
                          "first [wall s]",
    "sim.min_subscribers": "lockstep: sensor subscribers to wait for before the first sample",
    "sim.spin_down_after_failure": "apply rotor.spin_down_rate after a left-AMB failure",
    "sim.spin_margin": "realtime: sleep to this long before each period's deadline, spin the rest (0 = always "
                       "spin) [wall s]",
    "sim.record_tap": "publish the loop messages in batches on /plant/tap for a recorder",
    "sim.tap_batch": "samples per /plant/tap batch",
    "sim.run_id": "identity of the run in header.frame_id of its messages; others' messages are ignored",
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
    "controller.excite_axis": "axis whose sensor input gets the test excitation: '' (off) | xb | yb | xs | ys",
    "controller.excite_signal": "test excitation: stepped_sine | multisine | chirp",
    "controller.excite_amplitude": "test excitation amplitude (of the sine, each tone, the sweep) [m]",
    "controller.excite_frequencies": "test excitation frequencies (stepped sine steps, multisine tones; "
                                     "chirp: start, stop) [Hz]",
    "controller.excite_start": "simulation time the test excitation starts [s]",
    "controller.excite_settle": "stepped sine: settling time of each step before its window [s]",
    "controller.excite_cycles": "stepped sine: least number of whole periods in each step's window",
    "controller.excite_window": "stepped sine: least length of each step's window [s]",
    "controller.excite_duration": "multisine: length (0 = to the end); chirp: sweep time [s]",
    "controller.excite_at": "who adds the test excitation to the reading: controller (our controller) | plant "
                            "(the plant publishes reading + excitation: any controller sees it)",
}

def _int_range(name: str, value: object, lo: int, hi: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ParameterError(name, value, f"must be an integer in [{lo}, {hi}]")


@dataclass(frozen=True)
class SampleRate:
    """The loop's sample rate: the plant samples the sensors and steps at it, the controller runs at it."""

    rate_hz: float = 20000.0  # control (sample) rate [Hz]

    def __post_init__(self) -> None:
        positive("controller.rate_hz", self.rate_hz)
        if self.rate_hz > 1.0e8:
            raise ParameterError("controller.rate_hz", self.rate_hz, "must be <= 1e8")


@dataclass(frozen=True)
class Group:
    """One parameter group: names ``{prefix}.{field}`` for the fields of ``cls``; built as attribute ``attr``."""

    prefix: str
    attr: str
    cls: type


Check = Callable[[dict[str, Any], dict[str, Value], str], None]


class Schema:
    """Parameter groups, their descriptions, the run-time tunable names and the cross-checks of one level.

    ``foreign`` are the prefixes of groups owned by a package above: a lower node accepts such names in a
    params file (one file serves every node) and leaves their checking to the owner. A name declared by two
    groups (``controller.rate_hz``: the plant's :class:`SampleRate` and the controller's PID) must have the
    same default in both.
    """

    def __init__(self, groups: Sequence[Group], descriptions: Mapping[str, str], tunable: frozenset[str] = frozenset(),
                 checks: Sequence[Check] = (), foreign: tuple[str, ...] = ()) -> None:
        self.groups = tuple(groups)
        self.descriptions = dict(descriptions)
        self.tunable = tunable
        self.checks = tuple(checks)
        self.foreign = foreign
        self._specs: dict[str, ParamSpec] = {}
        for g in self.groups:
            for f in fields(g.cls):
                name = f"{g.prefix}.{f.name}"
                if f.default is not MISSING:
                    default = f.default
                elif f.default_factory is not MISSING:
                    default = f.default_factory()
                else:  # pragma: no cover - every field has a default
                    raise RuntimeError(name)
                old = self._specs.get(name)
                if old is not None and old.default != default:  # pragma: no cover - a schema definition error
                    raise RuntimeError(f"{name}: defaults {old.default!r} and {default!r} differ between groups")
                self._specs[name] = ParamSpec(name, default, self.descriptions.get(name, name), name not in tunable)

    def extend(self, groups: Sequence[Group], descriptions: Mapping[str, str], tunable: frozenset[str] = frozenset(),
               checks: Sequence[Check] = (), foreign: tuple[str, ...] = ()) -> Schema:
        """This schema plus the groups of a level above (whose prefixes stop being foreign)."""
        return Schema([*self.groups, *groups], {**self.descriptions, **descriptions}, self.tunable | tunable,
                      [*self.checks, *checks], foreign)

    def specs(self) -> dict[str, ParamSpec]:
        """All parameters by dotted name."""
        return self._specs

    def defaults(self) -> dict[str, Value]:
        """Flat default values of every parameter."""
        return {k: s.default for k, s in self._specs.items()}

    def is_foreign(self, key: str) -> bool:
        return key.startswith(tuple(f"{p}." for p in self.foreign)) and key not in self._specs

    def unknown(self, key: str, value: object, source: str = "") -> ConfigError:
        """The error for a name that is no parameter: the nearest known names, else the groups."""
        near = difflib.get_close_matches(key, self._specs, n=3, cutoff=0.75)
        if not near and "." in key:  # a typo in the group: the same field name under another group
            field_name = key.split(".", 1)[1]
            near = [k for k in self._specs if k.split(".", 1)[1] == field_name][:3]
        if near:
            quoted = [repr(k) for k in near]
            hint = "did you mean " + (" or ".join(quoted) if len(quoted) < 3 else
                                      f"{', '.join(quoted[:-1])} or {quoted[-1]}") + "?"
        else:
            groups = sorted({k.split(".")[0] for k in self._specs} | set(self.foreign))
            hint = f"the groups are {', '.join(groups)}"
        return ConfigError(key, value, f"unknown parameter; {hint} (every parameter is in paper_defaults.yaml)",
                           source)

    def coerce(self, key: str, value: object, source: str = "") -> Value:
        """Check ``value`` against the type of ``key``'s default; ints are accepted for floats."""
        spec = self._specs.get(key)
        if spec is None:
            raise self.unknown(key, value, source)
        return _coerce_to(spec.default, key, value, source)

    def build(self, values: Mapping[str, object], source: str = "") -> tuple[dict[str, Any], dict[str, Value]]:
        """Merge ``values`` over the defaults, check every key, type, bound and cross-check.

        Returns the built group objects by attribute and the flat values. Foreign names are dropped.
        """
        flat = self.defaults()
        for k, v in values.items():
            if self.is_foreign(k):
                continue
            flat[k] = self.coerce(k, v, source)
        built: dict[str, Any] = {}
        for g in self.groups:
            kwargs = {f.name: flat[f"{g.prefix}.{f.name}"] for f in fields(g.cls)}
            try:
                built[g.attr] = g.cls(**kwargs)
            except ParameterError as e:
                key = f"{g.prefix}.{e.name.split('.')[-1]}"
                raise ConfigError(key, e.value, e.bound, source) from None
        for check in self.checks:
            check(built, flat, source)
        return built, flat


def _coerce_to(d: Value, key: str, value: object, source: str) -> Value:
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


def failure_list(f: FailureParams) -> list[dict[str, Any]]:
    """The scheduled failures as ``{kind, time, target, duration, value}`` sorted by time."""
    items: list[dict[str, Any]] = []
    if f.time >= 0.0:
        items.append({"kind": f.kind, "time": f.time, "target": f.target, "duration": f.duration,
                      "value": f.value})
    for i, kind in enumerate(f.schedule_kinds):
        items.append({"kind": kind, "time": f.schedule_times[i], "target": f.schedule_targets[i],
                      "duration": f.schedule_durations[i], "value": f.schedule_values[i]})
    return sorted(items, key=lambda e: e["time"])


def _check_failures(built: dict[str, Any], flat: dict[str, Value], source: str) -> None:
    fail: FailureParams = built["failure"]
    n = len(fail.schedule_kinds)
    for name in ("schedule_times", "schedule_targets", "schedule_durations", "schedule_values"):
        if len(getattr(fail, name)) != n:
            raise ConfigError(f"failure.{name}", getattr(fail, name),
                              f"must have the same length as failure.schedule_kinds ({n})", source)
    from .faults import check_failure

    for ev in failure_list(fail):
        reason = check_failure(ev["kind"], ev["target"], ev["duration"], ev["value"])
        if reason:
            raise ConfigError("failure.kind" if ev["time"] == fail.time else "failure.schedule_kinds",
                              ev["kind"], reason, source)
        if ev["time"] < 0.0:
            raise ConfigError("failure.schedule_times", ev["time"], "must be >= 0", source)


def _check_preload(built: dict[str, Any], flat: dict[str, Value], source: str) -> None:
    ntz: NtzcbParams = built["ntzcb"]
    if ntz.spring_stiffness * ntz.clearance >= ntz.magnet_force:
        raise ConfigError("ntzcb.spring_stiffness", ntz.spring_stiffness,
                          f"spring preload ks * ntzcb.clearance = {ntz.spring_stiffness * ntz.clearance:.4g} N must be "
                          f"< the electromagnet force Fm = {ntz.magnet_force:.4g} N (ntzcb.coil_turns, coil_current, "
                          "pole_area, magnet_gap): else the MSPs never reach the race", source)


MAX_AUTO_SUBSTEPS = 10000  # sim.substeps' own bound: beyond it a run only crawls (and int overflow lies further)


def _check_substeps(built: dict[str, Any], flat: dict[str, Value], source: str) -> None:
    """Automatic substeps (``sim.substeps = 0``) must stay within ``sim.substeps``' bound: a rotor or catcher
    made absurdly stiff (a tiny mass or inertia, a huge contact stiffness) or a very low rate would need
    millions of RK4 substeps per control period (or overflow the count), which the core cannot run."""
    if built["sim"].substeps:
        return
    import numpy as np

    from ntzcb_sim_node.core.linear import linear_plant_model
    from ntzcb_sim_node.core.state import Support

    try:
        params = plant_fields(built, flat)["plant"]
    except ParameterError:  # a cross-group bound of PlantParams: reported where the config is built
        return
    rate = built["rate"].rate_hz
    # Screen with the linear model at the engaged statics (numpy only; it matches plant.stiffest_rate to 1e-6
    # for the NTZCB and bounds it for the conventional catcher); near or above the bound, the core's own count.
    try:
        lin = linear_plant_model(params, Support.ntzcb())
        w = float(np.max(np.abs(np.linalg.eigvals(lin.a))))
    except (ValueError, ArithmeticError, RuntimeError, np.linalg.LinAlgError):
        w = math.inf
    if math.isfinite(w) and w / rate / 0.4 <= MAX_AUTO_SUBSTEPS / 4:  # 0.4: plant.SUBSTEP_OMEGA_H
        return
    from ntzcb_sim_node.core.plant import auto_substeps  # the numba kernels: loaded only for such a plant

    try:
        n: float = auto_substeps(params, 1.0 / rate)
    except (OverflowError, ValueError):  # an infinite stiffest mode
        n = math.inf
    if n > MAX_AUTO_SUBSTEPS:
        raise ConfigError("sim.substeps", 0, f"0 (automatic) would need {n:.3g} RK4 substeps per control period at "
                          f"controller.rate_hz = {rate:g} Hz (> {MAX_AUTO_SUBSTEPS}): the plant's stiffest mode is "
                          "too fast for the rate (check the masses, inertias and contact stiffness, or raise the "
                          "rate)", source)


def _check_excitation(built: dict[str, Any], flat: dict[str, Value], source: str) -> None:
    exc: ExcitationParams = built["excitation"]
    bound = check_nyquist(exc, built["rate"].rate_hz)
    if bound:
        raise ConfigError("controller.excite_frequencies", exc.excite_frequencies, bound, source)


PLANT_SCHEMA = Schema(
    [Group("rotor", "rotor", RotorParams), Group("amb", "amb", AmbParams), Group("ntzcb", "ntzcb", NtzcbParams),
     Group("sensor", "sensor", SensorParams), Group("catcher", "catcher", CatcherParams),
     Group("conventional_cb", "conventional_cb", ConventionalCbParams),
     Group("controller", "rate", SampleRate), Group("controller", "excitation", ExcitationParams),
     Group("sim", "sim", SimParams), Group("failure", "failure", FailureParams)],
    DESCRIPTIONS, checks=[_check_failures, _check_preload, _check_substeps, _check_excitation],
    foreign=("controller",),
)


@dataclass(frozen=True)
class PlantConfig:
    """A validated configuration of what the plant and the failure injector need."""

    plant: PlantParams
    sim: SimParams
    failure: FailureParams
    rate_hz: float  # the loop's sample rate (controller.rate_hz) [Hz]
    flat: dict[str, Value]
    excitation: ExcitationParams  # the test excitation (controller.excite_*; off by default)

    def failures(self) -> list[dict[str, Any]]:
        """The scheduled failures as ``{kind, time, target, duration, value}`` sorted by time."""
        return failure_list(self.failure)


def plant_fields(built: dict[str, Any], flat: dict[str, Value]) -> dict[str, Any]:
    """The :class:`PlantConfig` fields from the groups built by a schema that contains :data:`PLANT_SCHEMA`."""
    plant = PlantParams(built["rotor"], built["amb"], built["ntzcb"], built["sensor"], built["catcher"],
                        built["conventional_cb"])
    return {"plant": plant, "sim": built["sim"], "failure": built["failure"], "rate_hz": built["rate"].rate_hz,
            "flat": flat, "excitation": built["excitation"]}


def validate_plant(values: Mapping[str, object], source: str = "") -> PlantConfig:
    """Validate ``values`` against :data:`PLANT_SCHEMA` (controller names other than the rate are foreign)."""
    built, flat = PLANT_SCHEMA.build(values, source)
    return PlantConfig(**plant_fields(built, flat))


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
