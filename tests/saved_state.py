"""The layer's saved-state format (fmi_export/layer_core.c), for tests that take a state apart.

A serialised state is a header (the SRVOFMU mark, the format version, the model identifier and
GUID each after its length, the machine state, the time, the payload's size and an FNV-1a checksum
over everything with the checksum's own 8 bytes as zero), then the back end's payload. ``sealed``
gives a changed state a valid size and checksum, as someone crafting a state would.
"""
from __future__ import annotations

import struct


def payload_start(state: bytes) -> int:
    at = 16
    for _ in range(2):
        at += 8 + int.from_bytes(state[at:at + 8], "little")
    return at + 32


def payload(state: bytes) -> bytes:
    return bytes(state[payload_start(state):])


def checksum(data: bytes, at: int) -> int:
    value = 14695981039346656037
    for i, byte in enumerate(data):
        value = ((value ^ (0 if at <= i < at + 8 else byte)) * 1099511628211) & 0xFFFFFFFFFFFFFFFF
    return value


def sealed(state: bytes, new_payload: bytes) -> bytes:
    """state with new_payload in place of its own, its size and checksum made to match."""
    start = payload_start(state)
    data = bytearray(state[:start] + new_payload)
    data[start - 16:start - 8] = len(new_payload).to_bytes(8, "little")
    data[start - 8:start] = checksum(bytes(data), start - 8).to_bytes(8, "little")
    return bytes(data)


def doubles(data: bytes) -> list[float]:
    return list(struct.unpack(f"<{len(data) // 8}d", data[:len(data) // 8 * 8]))
