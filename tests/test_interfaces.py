"""Every custom message and service imports and survives a serialization round trip."""

from __future__ import annotations

import math

import pytest
from rclpy.serialization import deserialize_message, serialize_message

from msgs_config.msg import CoilCurrentCommand, FailureEvent, PlantState, RotorDisplacement
from msgs_config.srv import InjectFailure


def _filled(msg_type: type) -> object:
    """An instance whose every numeric field holds a distinct non-zero value."""
    msg = msg_type()
    for i, (name, typ) in enumerate(msg.get_fields_and_field_types().items(), start=1):
        value = getattr(msg, name)
        if typ.startswith("float64["):
            setattr(msg, name, [math.pi * (i + j) * 1e-6 for j in range(len(value))])
        elif typ.startswith("boolean["):
            setattr(msg, name, [bool((i + j) % 2) for j in range(len(value))])
        elif typ == "float64":
            setattr(msg, name, -1.25e-6 * i)
        elif typ in ("uint64", "uint8"):
            setattr(msg, name, i + 1)
        elif typ == "boolean":
            setattr(msg, name, True)
        elif typ == "string":
            setattr(msg, name, f"{name}-{i}")
        elif typ == "std_msgs/Header":
            msg.header.stamp.sec = 12
            msg.header.stamp.nanosec = 345_000
            msg.header.frame_id = "rotor"
    return msg


ALL_TYPES = [
    RotorDisplacement,
    CoilCurrentCommand,
    PlantState,
    FailureEvent,
    InjectFailure.Request,
    InjectFailure.Response,
]


@pytest.mark.parametrize("msg_type", ALL_TYPES, ids=lambda t: t.__name__)
def test_round_trip(msg_type: type) -> None:
    msg = _filled(msg_type)
    data = serialize_message(msg)
    back = deserialize_message(data, msg_type)
    assert back == msg
    # Guard against a vacuous comparison: the message carries non-default content.
    assert back != msg_type()


def test_rotor_displacement_fields_in_metres() -> None:
    msg = RotorDisplacement(xb=1.5e-6, yb=-2.5e-6, xs=3.5e-7, ys=-4.5e-7)
    back = deserialize_message(serialize_message(msg), RotorDisplacement)
    assert (back.xb, back.yb, back.xs, back.ys) == (1.5e-6, -2.5e-6, 3.5e-7, -4.5e-7)
    assert back.get_fields_and_field_types()["header"] == "std_msgs/Header"


def test_service_type_is_a_service() -> None:
    assert hasattr(InjectFailure, "Request") and hasattr(InjectFailure, "Response")
    assert "kind" in InjectFailure.Request.get_fields_and_field_types()
    assert "accepted" in InjectFailure.Response.get_fields_and_field_types()
