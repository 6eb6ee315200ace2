"""Repair of an MCAP bag file cut short (a recorder killed with ``kill -9``).

Our recorder writes complete MCAP chunks every ``flush_period``; a killed recorder leaves a file
whose records are all whole except perhaps a torn last one, but with no summary, footer or end
magic, which some readers (``rosbags``) require. ``repair_mcap`` drops a torn tail record and
appends a DataEnd record, a summary-less Footer and the end magic: nothing that was flushed is
lost, and readers then scan the chunks.
"""

from __future__ import annotations

import struct
from pathlib import Path

MAGIC = b"\x89MCAP0\r\n"
OP_FOOTER, OP_DATA_END = 0x02, 0x0F


def mcap_is_complete(path: Path) -> bool:
    with open(path, "rb") as f:
        f.seek(0, 2)
        if f.tell() < 2 * len(MAGIC) + 29:
            return False
        f.seek(-len(MAGIC), 2)
        return f.read() == MAGIC


def repair_mcap(path: str | Path) -> int:
    """Make an unterminated MCAP file readable; returns the bytes of torn tail dropped.

    Raises ValueError when the file does not start like an MCAP file.
    """
    path = Path(path)
    data = path.read_bytes()
    if not data.startswith(MAGIC):
        raise ValueError(f"{path}: not an MCAP file (bad start magic)")
    if mcap_is_complete(path):
        return 0
    pos = len(MAGIC)
    end = pos
    while pos + 9 <= len(data):  # records: opcode (1), length (8), body
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        nxt = pos + 9 + length
        if nxt > len(data):
            break
        if data[pos] in (OP_FOOTER, OP_DATA_END):  # a half-written ending: rewrite it
            break
        end = pos = nxt
    dropped = len(data) - end
    tail = bytes([OP_DATA_END]) + struct.pack("<QI", 4, 0)
    tail += bytes([OP_FOOTER]) + struct.pack("<QQQI", 20, 0, 0, 0)
    with open(path, "r+b") as f:
        f.truncate(end)
        f.seek(end)
        f.write(tail + MAGIC)
    return dropped
