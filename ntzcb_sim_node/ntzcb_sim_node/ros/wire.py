"""Fast CDR encoding of the loop messages (the per-sample hot path), byte-compatible with rclpy's.

``RotorDisplacement``, ``CoilCurrentCommand`` and ``PlantState`` have a fixed layout for a given
``header.frame_id``, and ``rosgraph_msgs/Clock`` always: XCDR1 little-endian, encapsulation ``00 01 00 00``.
Packing them with :mod:`struct` costs well under a microsecond, against several microseconds for building a
generated message object field by field (``PlantState``, every ``sim.state_decimation`` samples: ~60 µs
through rclpy, which made every 20th period of a 20 kHz realtime run late). ``tests/test_wire.py`` checks
the bytes against ``rclpy.serialization``.

The ``frame_id`` of our loop messages is the run's identity, ``sim.run_id`` (``""`` for nodes started by
hand). A :class:`LoopWire` encodes with its run's identity and decodes only messages that carry it: any
other message (another run's, a foreign node's) decodes to ``None`` (the fast path compares the string
in place; a message of another layout falls back to rclpy's deserializer, then compares). The module-level
functions are the ``""`` identity's encoders and decoders that accept any identity.
"""

from __future__ import annotations

import struct

from rclpy.serialization import deserialize_message

from msgs_config.msg import CoilCurrentCommand, RotorDisplacement
from ntzcb_sim_node.ros.cdr import frame_field

ENCAP = b"\x00\x01\x00\x00"
_CLOCK = struct.Struct("<4siI")

STATE_DOUBLES = 44  # float64 fields of PlantState (arrays counted element by element)

Sensor = tuple[int, int, tuple[float, float, float, float], tuple[bool, bool, bool, bool]]
Command = tuple[int, int, tuple[float, float, float, float], bool]


def split_ns(ns: int) -> tuple[int, int]:
    return ns // 1_000_000_000, ns % 1_000_000_000


class LoopWire:
    """The loop messages of one run (identity ``run_id`` in ``header.frame_id``)."""

    def __init__(self, run_id: str = "") -> None:
        self.run_id = run_id
        frame = frame_field(run_id)
        n = len(frame)
        # stamp sec, nanosec, frame_id (length, chars, NUL, padding), seq, 4 float64, 4 / 2 bool
        self._sensor = struct.Struct(f"<4siI{n}sQ4d4?")
        self._command = struct.Struct(f"<4siI{n}sQ4d2?")
        # stamp, frame_id, seq, support_mode, 3 bool, padding to 8, the 44 float64 of PlantState in its order
        self._state = struct.Struct(f"<4siI{n}sQB3?4x{STATE_DOUBLES}d")
        self._sensor_decode = struct.Struct(f"<iI{n}xQ4d4?")
        self._command_decode = struct.Struct(f"<iI{n}xQ4d2?")
        self._frame = frame
        self._id = frame[:4 + len(run_id) + 1]  # length and characters: compared; the padding is not
        self._id_end = 12 + len(self._id)

    def encode_sensor(self, ns: int, seq: int, xb: float, yb: float, xs: float, ys: float,
                      v0: bool = True, v1: bool = True, v2: bool = True, v3: bool = True) -> bytes:
        sec, nsec = split_ns(ns)
        return self._sensor.pack(ENCAP, sec, nsec, self._frame, seq, xb, yb, xs, ys, v0, v1, v2, v3)

    def encode_command(self, ns: int, seq: int, i_xb: float, i_yb: float, i_xa: float, i_ya: float,
                       left_active: bool, right_active: bool = True) -> bytes:
        sec, nsec = split_ns(ns)
        return self._command.pack(ENCAP, sec, nsec, self._frame, seq, i_xb, i_yb, i_xa, i_ya, left_active,
                                  right_active)

    def encode_state(self, ns: int, seq: int, support_mode: int, left_amb_active: bool, right_amb_active: bool,
                     magnet_on: bool, values: list[float]) -> bytes:
        """A PlantState; ``values`` are its 44 float64 in the order of the definition (``q``, ``q_dot``,
        ``xb`` .. ``ya``, ``xp1`` .. ``vp2``, contact forces x, y, penetrations x, y, ``magnet_force``,
        ``amb_force``, ``applied_current``, ``speed_rpm``)."""
        sec, nsec = split_ns(ns)
        return self._state.pack(ENCAP, sec, nsec, self._frame, seq, support_mode, left_amb_active,
                                right_amb_active, magnet_on, *values)

    def _ours(self, raw: bytes, size: int) -> bool:
        return len(raw) == size and raw[:2] == b"\x00\x01" and raw[12:self._id_end] == self._id

    def decode_sensor(self, raw: bytes) -> Sensor | None:
        """``(stamp_ns, seq, (xb, yb, xs, ys), valid)`` of a RotorDisplacement of this run, else None."""
        if self._ours(raw, self._sensor.size):
            sec, nsec, seq, xb, yb, xs, ys, v0, v1, v2, v3 = self._sensor_decode.unpack_from(raw, 4)
            return sec * 1_000_000_000 + nsec, seq, (xb, yb, xs, ys), (v0, v1, v2, v3)
        return _sensor_any(raw, self.run_id)

    def decode_command(self, raw: bytes) -> Command | None:
        """``(stamp_ns, seq, (i_xb, i_yb, i_xa, i_ya), left_active)`` of a CoilCurrentCommand of this run, else
        None."""
        if self._ours(raw, self._command.size):
            sec, nsec, seq, a, b, c, d, left, _right = self._command_decode.unpack_from(raw, 4)
            return sec * 1_000_000_000 + nsec, seq, (a, b, c, d), left
        return _command_any(raw, self.run_id)


def _sensor_any(raw: bytes, run_id: str | None) -> Sensor | None:
    m = deserialize_message(raw, RotorDisplacement)
    if run_id is not None and m.header.frame_id != run_id:
        return None
    v = tuple(bool(b) for b in m.valid)
    return (m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec, m.seq, (m.xb, m.yb, m.xs, m.ys),
            (v[0], v[1], v[2], v[3]))


def _command_any(raw: bytes, run_id: str | None) -> Command | None:
    m = deserialize_message(raw, CoilCurrentCommand)
    if run_id is not None and m.header.frame_id != run_id:
        return None
    return (m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec, m.seq,
            (m.i_xb, m.i_yb, m.i_xa, m.i_ya), m.left_active)


def frame_id(raw: bytes) -> str:
    """The ``header.frame_id`` (run identity) of a serialized message with a leading std_msgs/Header."""
    (n,) = struct.unpack_from("<I", raw, 12)
    return raw[16:16 + n].rstrip(b"\0").decode(errors="replace")


_ANONYMOUS = LoopWire("")
encode_sensor = _ANONYMOUS.encode_sensor
encode_command = _ANONYMOUS.encode_command


def encode_clock(ns: int) -> bytes:
    sec, nsec = split_ns(ns)
    return _CLOCK.pack(ENCAP, sec, nsec)


def decode_sensor(raw: bytes) -> Sensor:
    """``(stamp_ns, seq, (xb, yb, xs, ys), valid)`` of a serialized RotorDisplacement (any identity)."""
    w = _ANONYMOUS
    if w._ours(raw, w._sensor.size):
        sec, nsec, seq, xb, yb, xs, ys, v0, v1, v2, v3 = w._sensor_decode.unpack_from(raw, 4)
        return sec * 1_000_000_000 + nsec, seq, (xb, yb, xs, ys), (v0, v1, v2, v3)
    out = _sensor_any(raw, None)
    assert out is not None
    return out


def decode_command(raw: bytes) -> Command:
    """``(stamp_ns, seq, (i_xb, i_yb, i_xa, i_ya), left_active)`` of a serialized CoilCurrentCommand (any
    identity)."""
    w = _ANONYMOUS
    if w._ours(raw, w._command.size):
        sec, nsec, seq, a, b, c, d, left, _right = w._command_decode.unpack_from(raw, 4)
        return sec * 1_000_000_000 + nsec, seq, (a, b, c, d), left
    out = _command_any(raw, None)
    assert out is not None
    return out
