"""The hand-packed CDR of the loop messages decodes to the same messages with rclpy, and back."""

from __future__ import annotations

import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock

from msgs_config.msg import CoilCurrentCommand, RotorDisplacement
from ntzcb_sim_node.ros import wire

NS = 12_345_678_901


def test_sensor_encoding_matches_rclpy() -> None:
    raw = wire.encode_sensor(NS, 246_913, 1.5e-6, -2.25e-6, 3.125e-7, -4.0e-7, True, False, True, True)
    m = deserialize_message(raw, RotorDisplacement)
    assert (m.header.stamp.sec, m.header.stamp.nanosec) == (12, 345_678_901)
    assert m.header.frame_id == "" and m.seq == 246_913
    assert (m.xb, m.yb, m.xs, m.ys) == (1.5e-6, -2.25e-6, 3.125e-7, -4.0e-7)
    assert list(m.valid) == [True, False, True, True]
    ref = serialize_message(m)
    assert len(ref) == len(raw)
    assert wire.decode_sensor(ref) == (NS, 246_913, (1.5e-6, -2.25e-6, 3.125e-7, -4.0e-7), (True, False, True, True))


def test_command_encoding_matches_rclpy() -> None:
    raw = wire.encode_command(NS, 99, 0.25, -0.075, 1.0e-3, -2.5, False)
    m = deserialize_message(raw, CoilCurrentCommand)
    assert m.seq == 99 and (m.i_xb, m.i_yb, m.i_xa, m.i_ya) == (0.25, -0.075, 1.0e-3, -2.5)
    assert not m.left_active and m.right_active
    assert wire.decode_command(serialize_message(m)) == (NS, 99, (0.25, -0.075, 1.0e-3, -2.5), False)


def test_clock_encoding_matches_rclpy() -> None:
    m = deserialize_message(wire.encode_clock(NS), Clock)
    assert (m.clock.sec, m.clock.nanosec) == (12, 345_678_901)


def test_foreign_layout_falls_back_to_rclpy() -> None:
    m = RotorDisplacement(seq=5, xb=1e-6)
    m.header.frame_id = "rotor_b"
    ns, seq, y, valid = wire.decode_sensor(serialize_message(m))
    assert seq == 5 and y[0] == 1e-6 and ns == 0 and valid == (False, False, False, False)


@pytest.mark.parametrize("run_id", ["", "a", "0123456789ab", "x" * 32])
def test_run_identity_in_frame_id_matches_rclpy_and_filters_other_runs(run_id: str) -> None:
    """A LoopWire's messages are rclpy's with header.frame_id = the run identity; it decodes only its own."""
    w = wire.LoopWire(run_id)
    raw = w.encode_sensor(NS, 17, 1.5e-6, -2.0e-6, 3.0e-7, 4.0e-7, True, True, False, True)
    m = deserialize_message(raw, RotorDisplacement)
    assert m.header.frame_id == run_id and m.seq == 17 and m.xb == 1.5e-6 and list(m.valid) == [True, True, False, True]
    ref = serialize_message(m)
    assert len(ref) == len(raw)
    assert w.decode_sensor(ref) == w.decode_sensor(raw) == (NS, 17, (1.5e-6, -2.0e-6, 3.0e-7, 4.0e-7),
                                                            (True, True, False, True))
    c = w.encode_command(NS, 9, 0.1, 0.2, 0.3, 0.4, False)
    mc = deserialize_message(c, CoilCurrentCommand)
    assert mc.header.frame_id == run_id and mc.seq == 9 and not mc.left_active and mc.right_active
    assert len(serialize_message(mc)) == len(c) and w.decode_command(c) == (NS, 9, (0.1, 0.2, 0.3, 0.4), False)
    assert wire.frame_id(c) == run_id
    other = wire.LoopWire(run_id + "z" if len(run_id) < 32 else "y")
    assert other.decode_sensor(raw) is None and other.decode_command(c) is None  # another run's: not taken
    assert other.decode_sensor(ref) is None  # also through rclpy's decoder
    assert wire.decode_sensor(raw)[1] == 17 and wire.decode_command(c)[1] == 9  # module level: any identity


@pytest.mark.parametrize("run_id", ["", "0123456789ab", "x" * 32])
def test_plant_state_encoding_is_rclpys_bytes(run_id: str) -> None:
    """The hand-packed PlantState is byte for byte what rclpy serializes for the same message."""
    from msgs_config.msg import PlantState

    values = [(-1.0) ** i * (i + 1) * 1.25e-7 for i in range(wire.STATE_DOUBLES)]
    raw = wire.LoopWire(run_id).encode_state(NS, 4_321, PlantState.MODE_TRANSITION, False, True, True, values)
    m = PlantState()
    m.header.stamp.sec, m.header.stamp.nanosec = 12, 345_678_901
    m.header.frame_id = run_id
    m.seq, m.support_mode = 4_321, PlantState.MODE_TRANSITION
    m.left_amb_active, m.right_amb_active, m.magnet_on = False, True, True
    it = iter(values)

    def take(n: int) -> list[float]:
        return [next(it) for _ in range(n)]
    m.q, m.q_dot = take(4), take(4)
    m.xb, m.yb, m.xs, m.ys, m.xa, m.ya = take(6)
    m.xp1, m.xp2, m.vp1, m.vp2 = take(4)
    m.contact_force_x, m.contact_force_y, m.penetration_x, m.penetration_y = take(4), take(4), take(4), take(4)
    (m.magnet_force,) = take(1)
    m.amb_force, m.applied_current = take(4), take(4)
    (m.speed_rpm,) = take(1)
    assert next(it, None) is None
    # rclpy leaves its alignment padding uninitialised (varying bytes): same length, same message, and ours
    # zero-padded
    assert len(raw) == len(serialize_message(m))
    back = deserialize_message(raw, PlantState)
    assert back == m and back.seq == 4_321 and back.speed_rpm == values[-1] and list(back.q) == values[:4]
    assert deserialize_message(serialize_message(back), PlantState) == m
    offset = 4 + 8 + len(wire.frame_field(run_id)) + 8 + 4  # encapsulation, stamp, frame_id, seq, 4 x uint8
    assert raw[offset:offset + 4] == b"\0" * 4
