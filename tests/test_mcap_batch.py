"""The batched MCAP writer writes the bytes rosbags' writer writes; the compiled peeks agree with cdr_peek."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from ntzcb_sil.cdr_peek import header_seq, stamp_ns
from ntzcb_sil.mcap_batch import BatchWriter
from ntzcb_sil.mcap_kernel import peek_many
from ntzcb_sil.record_stats import SeqTrack
from ntzcb_sim_node import wire

TS = get_typestore(Stores.ROS2_KILTED)


def _messages(n: int, seed: int = 1) -> list[tuple[int, int, bytes]]:
    rng = np.random.default_rng(seed)
    return [(int(rng.integers(0, 3)), k * 50_000 + int(rng.integers(0, 3)), rng.bytes(int(rng.integers(12, 120))))
            for k in range(n)]


def _write(path: Path, cls: type[Writer], msgs: list[tuple[int, int, bytes]], batched: bool, every: int) -> bytes:
    w = cls(path, version=9, storage_plugin=StoragePlugin.MCAP)
    w.open()
    conns = [w.add_connection(f"/t{i}", "std_msgs/msg/String", typestore=TS) for i in range(3)]
    for start in range(0, len(msgs), every):
        part = msgs[start:start + every]
        if batched:
            assert isinstance(w, BatchWriter)
            w.write_many(np.array([conns[c].id for c, _t, _d in part]), np.array([t for _c, t, _d in part]),
                         np.array([len(d) for _c, _t, d in part]), b"".join(d for _c, _t, d in part))
        else:
            for c, t, d in part:
                w.write(conns[c], t, d)
        assert w.storage is not None
        w.storage.close_chunk()  # type: ignore[attr-defined]
    w.close()
    return (path / f"{path.name}.mcap").read_bytes() + (path / "metadata.yaml").read_bytes()


@pytest.mark.parametrize("batched", [True, False])
def test_batch_writer_writes_rosbags_bytes(tmp_path: Path, batched: bool) -> None:
    msgs = _messages(3000)
    ref = _write(tmp_path / "ref" / "bag", Writer, msgs, False, 700)
    mine = _write(tmp_path / "mine" / "bag", BatchWriter, msgs, batched, 700)
    assert mine == ref
    with Reader(tmp_path / "mine" / "bag") as r:
        got = [(c.topic, t, bytes(d)) for c, t, d in r.messages()]
    assert sorted(got, key=lambda m: m[1]) == got and len(got) == 3000
    assert {(f"/t{c}", t, d) for c, t, d in msgs} == set(got)


def test_peek_many_agrees_with_cdr_peek() -> None:
    raws = [wire.encode_sensor(k * 50_000 + 3, 10 * k, 1e-6, 2e-6, 3e-6, 4e-6) for k in range(20)]
    raws += [wire.encode_command(-7 * 10**9 + k, 2**40 + k, 0.1, 0.2, 0.3, 0.4, True) for k in range(20)]
    # a header with a frame_id (seq moves), little-endian XCDR2 (4-byte alignment of the seq), a clock, a stub
    framed = (b"\x00\x01\x00\x00" + (5).to_bytes(4, "little", signed=True) + (6).to_bytes(4, "little")
              + (4).to_bytes(4, "little") + b"abc\0" + (77).to_bytes(8, "little"))
    xcdr2 = (b"\x00\x07\x00\x00" + (5).to_bytes(4, "little") + (6).to_bytes(4, "little")
             + (2).to_bytes(4, "little") + b"a\0\0\0" + (78).to_bytes(8, "little"))
    raws += [framed, xcdr2, wire.encode_clock(123_456_789_012), b"\x00\x01\x00\x00\x01"]
    want_seq = np.array([True] * 42 + [False, False])
    sizes = np.array([len(r) for r in raws], np.int64)
    stamps, seqs = peek_many(sizes, np.frombuffer(b"".join(raws), np.uint8), want_seq)
    for i, raw in enumerate(raws):
        if len(raw) < 12:
            assert stamps[i] == -1
            continue
        assert stamps[i] == stamp_ns(raw)
        assert seqs[i] == (header_seq(raw) if want_seq[i] else -1)
    assert seqs[40] == 77 and seqs[41] == 78


def test_seq_track_add_many_is_add_in_order() -> None:
    rng = np.random.default_rng(7)
    for _ in range(2000):
        n = int(rng.integers(0, 30))
        seqs = np.maximum(np.cumsum(rng.choice([-3, 0, 1, 1, 1, 2, 5], size=n)) + int(rng.integers(0, 5)), 0)
        one, many = SeqTrack(), SeqTrack()
        for s in seqs:
            one.add(int(s))
        cut = int(rng.integers(0, n + 1))
        many.add_many(seqs[:cut])
        many.add_many(seqs[cut:])
        assert many == one
