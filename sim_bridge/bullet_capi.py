"""PyBullet's C API, for the compiled fast path's peg step (``tdavq_ros.fast.bullet``).

``pybullet.stepSimulation()`` and its three companions of a peg step cost 2.6x the step's own
physics, in argument parsing and tuple building. The same extension module also exports the C
API those functions call (``b3InitStepSimulationCommand``, ``b3SubmitClientCommandAndWaitStatus``
and so on). Called with the client handle pybullet keeps for a client id, those calls run the
same commands on the same world: the physics is the same, bit for bit.

pybullet does not expose that handle. It lives in the module's static table
``sPhysicsClients1[client id]``, whose offset this module reads from the extension's ELF symbol
table (the wheels ship it). Every step of that is checked, and any failure leaves the fast path
on the Python calls (``connect`` returns the reason instead):

- the extension is an ELF64 file with a symbol table naming ``sPhysicsClients1`` and the
  functions below;
- the load address computed from each exported function agrees;
- the handle found for the client id answers ``b3CanSubmitCommand`` and counts the same number
  of bodies as ``pybullet.getNumBodies``.

The C signatures are those of ``PhysicsClientC_API.h`` (bullet3, the 3.2.x series); the status
numbers and struct layouts the compiled step relies on are in ``tdavq_ros.fast.bullet``.
"""

from __future__ import annotations

import ctypes
import struct
from functools import lru_cache

import pybullet as pb

#: the C functions the compiled step calls, in the order of ``connect``'s tuple (after the handle)
FUNCTIONS = (
    "b3CanSubmitCommand",
    "b3SubmitClientCommandAndWaitStatus",
    "b3GetStatusType",
    "b3InitStepSimulationCommand",
    "b3CreatePoseCommandInit",
    "b3CreatePoseCommandSetBaseLinearVelocity",
    "b3CreatePoseCommandSetBaseAngularVelocity",
    "b3RequestActualStateCommandInit",
    "b3GetStatusActualState",
    "b3InitRequestContactPointInformation",
    "b3SetContactFilterBodyA",
    "b3GetContactPointInformation",
)
TABLE = "sPhysicsClients1"
MAX_CLIENTS = 1024  # pybullet.c's MAX_PHYSICS_CLIENTS


def _symbols(path: str, names: set[str]) -> dict[str, int]:
    """The values (offsets from the load address) of ``names`` in an ELF64 little-endian file's
    ``.symtab``, reading only its section headers, the symbol table and its strings."""
    with open(path, "rb") as f:
        head = f.read(64)
        if head[:4] != b"\x7fELF" or head[4] != 2 or head[5] != 1:
            raise OSError(f"{path} is not a 64-bit little-endian ELF file")
        (shoff,) = struct.unpack_from("<Q", head, 0x28)
        shentsize, shnum = struct.unpack_from("<HH", head, 0x3A)
        f.seek(shoff)
        table = f.read(shentsize * shnum)
        secs = [struct.unpack_from("<IIQQQQIIQQ", table, i * shentsize) for i in range(shnum)]
        symtab = next((s for s in secs if s[1] == 2), None)  # SHT_SYMTAB
        if symtab is None:
            raise OSError(f"{path} has no symbol table (stripped)")
        strtab = secs[symtab[6]]  # sh_link
        f.seek(strtab[4])
        strings = f.read(strtab[5])
        f.seek(symtab[4])
        syms = f.read(symtab[5])
    found: dict[str, int] = {}
    want = {n.encode(): n for n in names}
    for off in range(0, len(syms), 24):
        name, _info, _other, shndx, value, _size = struct.unpack_from("<IBBHQQ", syms, off)
        if not value or not shndx:
            continue
        end = strings.find(b"\0", name)
        key = strings[name:end]
        if key in want:
            found[want[key]] = value
    missing = names - found.keys()
    if missing:
        raise OSError(f"{path}'s symbol table lacks {sorted(missing)}")
    return found


@lru_cache(maxsize=1)
def _library() -> tuple[int, tuple[int, ...], ctypes.CDLL]:
    """(address of the client table, the functions' addresses, the library) in this process."""
    path = pb.__file__
    offsets = _symbols(path, {TABLE, *FUNCTIONS})
    lib = ctypes.CDLL(path)  # the module already loaded: dlopen returns it, not a copy
    addrs = [ctypes.cast(getattr(lib, n), ctypes.c_void_p).value or 0 for n in FUNCTIONS]
    bases = {a - offsets[n] for a, n in zip(addrs, FUNCTIONS)}
    if len(bases) != 1:
        raise OSError(f"{path}: its exported functions give {len(bases)} load addresses")
    for name in ("b3CanSubmitCommand", "b3GetNumBodies"):  # the checks' two calls
        getattr(lib, name).restype = ctypes.c_int
        getattr(lib, name).argtypes = [ctypes.c_void_p]
    return bases.pop() + offsets[TABLE], tuple(addrs), lib


def current(cid: int) -> int:
    """The handle pybullet's table holds for ``cid`` now (0 once that client is disconnected):
    a route checks it before each trial, so that it never calls a closed client's handle."""
    if not 0 <= cid < MAX_CLIENTS:
        return 0
    return ctypes.c_void_p.from_address(_library()[0] + 8 * int(cid)).value or 0


def connect(cid: int) -> tuple[int, ...] | str:
    """(client handle, *the FUNCTIONS' addresses) for pybullet's client ``cid``, or why not
    (a string) when any check fails."""
    try:
        _, addrs, lib = _library()
    except (OSError, ValueError, AttributeError, struct.error) as e:
        return str(e)
    if not 0 <= cid < MAX_CLIENTS:
        return f"client id {cid} is outside pybullet's table"
    handle = current(cid)
    if not handle or lib.b3CanSubmitCommand(handle) != 1:
        return f"pybullet's table has no connected client at id {cid}"
    n, m = lib.b3GetNumBodies(handle), pb.getNumBodies(physicsClientId=cid)
    if n != m:
        return f"the handle at id {cid} counts {n} bodies, pybullet {m}"
    return (handle, *addrs)
