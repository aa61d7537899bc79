"""The controller's parameter groups (``controller.*``) on top of the plant's schema.

:data:`CONTROLLER_SCHEMA` is :data:`ntzcb_sim_node.core.config.PLANT_SCHEMA` extended by the PID law
(:class:`~amb_controller_node.core.pid.PidParams`, whose ``rate_hz`` is the plant's ``controller.rate_hz``)
and the node options (:class:`ControllerOptions`). The test excitation ``controller.excite_*``
(:class:`~ntzcb_sim_node.core.excitation.ExcitationParams`, off by default) is a plant group: either core adds
it, as ``controller.excite_at`` says. The
controller node needs the plant groups too: its gravity feed-forward and its start-up stability check use the
plant model, support and delay.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ntzcb_sim_node.core.config import PLANT_SCHEMA, Group, PlantConfig, Value, plant_fields

from .pid import PidParams


@dataclass(frozen=True)
class ControllerOptions:
    """Controller node options beyond the PID law."""

    force: bool = False  # start even if the closed loop is predicted unstable at this rate/delay
    gravity_feedforward: bool = True  # add the static bias currents (weight share) as offsets


DESCRIPTIONS: dict[str, str] = {
    "controller.kp": "proportional gain kP [-]",
    "controller.ki": "integral gain kI [1/s]",
    "controller.kd": "derivative gain kD [s]",
    "controller.tau_d": "derivative filter time constant tauD [s]",
    "controller.sensor_gain": "sensor gain of the control chain [V/m]",
    "controller.amplifier_gain": "amplifier transconductance [A/V]",
    "controller.current_limit": "commanded current limit [A]",
    "controller.force": "start even when the loop is predicted unstable",
    "controller.gravity_feedforward": "add static bias currents as offsets",
}

# Parameters that may be changed while a node runs (controller gains are tunable live).
RUNTIME_TUNABLE = frozenset({"controller.kp", "controller.ki", "controller.kd", "controller.tau_d"})



CONTROLLER_SCHEMA = PLANT_SCHEMA.extend(
    [Group("controller", "pid", PidParams), Group("controller", "controller", ControllerOptions)],
    DESCRIPTIONS, RUNTIME_TUNABLE,
)


@dataclass(frozen=True)
class ControllerConfig(PlantConfig):
    """A validated configuration of what the controller node needs: the plant's groups plus its own."""

    pid: PidParams
    controller: ControllerOptions


def controller_fields(built: dict[str, Any], flat: dict[str, Value]) -> dict[str, Any]:
    """The :class:`ControllerConfig` fields from groups built by a schema containing :data:`CONTROLLER_SCHEMA`."""
    return {**plant_fields(built, flat), "pid": built["pid"], "controller": built["controller"]}


def validate_controller(values: Mapping[str, object], source: str = "") -> ControllerConfig:
    """Validate ``values`` against :data:`CONTROLLER_SCHEMA`."""
    built, flat = CONTROLLER_SCHEMA.build(values, source)
    return ControllerConfig(**controller_fields(built, flat))
