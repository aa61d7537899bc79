"""Compiled (numba) byte work of the recorder: MCAP message records, and stamps/sequence numbers of CDR messages.

A tap batch holds a few hundred to a few thousand messages; laying out their records with numpy array
operations costs ~0.14 us per message plus ~30 numpy calls per batch, one loop in numba ~0.02 us per message.
``python -m ntzcb_sil.mcap_kernel --warm-up`` (run by ``make setup``) compiles both into numba's cache.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from numba import njit

HEAD = 31  # op (1), record length (8), channel id (2), sequence (4), log time (8), publish time (8)


@njit(cache=True, nogil=True)
def _put(out: np.ndarray, at: int, value: int, width: int) -> None:
    for b in range(width):
        out[at + b] = (value >> (8 * b)) & 0xFF


@njit(cache=True, nogil=True)
def _get(data: np.ndarray, at: int, width: int) -> int:
    v = np.int64(0)
    for b in range(width):
        v |= np.int64(data[at + b]) << (8 * b)
    return int(v)


@njit(cache=True, nogil=True)
def layout_records(channels: np.ndarray, stamps: np.ndarray, sizes: np.ndarray,
                   data: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """MCAP message records (``op 0x05``, publish time = log time, sequence 0) of messages concatenated in
    ``data`` (``sizes[i]`` bytes each); returns the records and each record's offset in them."""
    n = len(sizes)
    total = HEAD * n
    for i in range(n):
        total += sizes[i]
    out = np.empty(total, np.uint8)
    offsets = np.empty(n, np.int64)
    src = 0
    dst = 0
    for i in range(n):
        size = sizes[i]
        offsets[i] = dst
        out[dst] = 0x05
        _put(out, dst + 1, size + HEAD - 9, 8)
        _put(out, dst + 9, channels[i], 2)
        _put(out, dst + 11, 0, 4)
        _put(out, dst + 15, stamps[i], 8)
        _put(out, dst + 23, stamps[i], 8)
        out[dst + HEAD:dst + HEAD + size] = data[src:src + size]
        src += size
        dst += HEAD + size
    return out, offsets


@njit(cache=True, nogil=True)
def peek_many(sizes: np.ndarray, data: np.ndarray, want_seq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Header stamp [ns] of each CDR message in ``data`` (-1: too short to hold one) and, where
    ``want_seq[i]``, the ``uint64 seq`` after the header (-1: too short; see cdr_peek.header_seq)."""
    n = len(sizes)
    stamps = np.full(n, -1, np.int64)
    seqs = np.full(n, -1, np.int64)
    src = 0
    for i in range(n):
        size = sizes[i]
        if size >= 12:
            sec = _get(data, src + 4, 4)
            if sec >= 2**31:
                sec -= 2**32
            stamps[i] = sec * 1_000_000_000 + _get(data, src + 8, 4)
            if want_seq[i] and size >= 16:
                rel = 12 + _get(data, src + 12, 4)
                align = 8 if data[src + 1] <= 1 else 4
                rel = (rel + align - 1) // align * align
                if 4 + rel + 8 <= size:
                    seqs[i] = _get(data, src + 4 + rel, 8)
        src += size
    return stamps, seqs


def warm_up() -> float:
    """Compile (or load from numba's cache) both kernels; returns the seconds it took."""
    t0 = time.monotonic()
    sizes = np.array([24], np.int64)
    data = np.frombuffer(bytes(24), np.uint8)  # read-only, as the recorder passes its batches
    layout_records(np.zeros(1, np.int64), np.zeros(1, np.int64), sizes, data)
    peek_many(sizes, data, np.ones(1, np.bool_))
    return time.monotonic() - t0


if __name__ == "__main__" and sys.argv[1:] == ["--warm-up"]:
    print(f"recorder kernels ready in {warm_up():.1f} s")
