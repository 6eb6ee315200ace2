"""NumPy's PCG64 and the three draws the learners make, in numba, on a state array.

The kernel draws from the learner's own ``numpy.random.Generator`` (``default_rng``: PCG64),
but a Generator passed into a numba function costs 25-55 us of unboxing per call: nothing for a
whole maze trial, too much for one peg step (about 10 us of PyBullet). So the kernel carries the
bit generator's state as six uint64 words (``pack``) and steps PCG64 itself; ``unpack`` writes
the state back into the Generator, which then goes on exactly where the kernel stopped.

Ported line for line from NumPy (numpy/random/src/pcg64/pcg64.h and
numpy/random/src/distributions/distributions.c, NumPy >= 2.1), the way numba ports them for its
own Generator support:

- PCG64: the 128-bit LCG ``state = state * MULT + inc`` and the XSL-RR output of the new state;
  ``next_uint32`` hands out the two halves of one 64-bit output (``has_uint32``/``uinteger``,
  part of the Generator's state);
- ``random()``: the top 53 bits of one 64-bit output;
- ``integers(0, n)`` (n <= 2**32): Lemire's bounded draw on ``next_uint32``, no draw for n = 1;
- ``zipf(a)``: NumPy's rejection sampler.

``test_fast.py`` checks every one against NumPy's own draws and end states.

numba's on-disk cache keys a function by its own file: the kernel's cached functions would
keep the code of this file they were compiled with; ``cache.py`` drops the caches of the
modules that call into it when it is newer.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

# the state array
S_HI, S_LO, INC_HI, INC_LO, HAS_U32, U32 = range(6)

_MULT_HI = np.uint64(0x2360ED051FC65DA4)  # PCG_DEFAULT_MULTIPLIER_128
_MULT_LO = np.uint64(0x4385DF649FCCF645)
_M32 = np.uint64(0xFFFFFFFF)
_S32 = np.uint64(32)
_MASK64 = (1 << 64) - 1
_INT64_MAX = 9223372036854775807.0


def pack(rng: np.random.Generator) -> np.ndarray:
    """The Generator's PCG64 state as the kernel's six words."""
    st = rng.bit_generator.state
    if st["bit_generator"] != "PCG64":
        raise TypeError(f"the kernel steps PCG64, not {st['bit_generator']}")
    s, inc = st["state"]["state"], st["state"]["inc"]
    words = [s >> 64, s & _MASK64, inc >> 64, inc & _MASK64, st["has_uint32"], st["uinteger"]]
    return np.array(words, dtype=np.uint64)


def unpack(rs: np.ndarray, rng: np.random.Generator) -> None:
    """Put the kernel's state back into the Generator."""
    w = [int(v) for v in rs]
    rng.bit_generator.state = {
        "bit_generator": "PCG64",
        "state": {"state": (w[S_HI] << 64) | w[S_LO], "inc": (w[INC_HI] << 64) | w[INC_LO]},
        "has_uint32": w[HAS_U32],
        "uinteger": w[U32],
    }


@njit(cache=True)
def _mul64(a: Any, b: Any) -> Any:
    """The 128-bit product of two uint64, as (high, low) words."""
    a0, a1 = a & _M32, a >> _S32
    b0, b1 = b & _M32, b >> _S32
    p00, p01, p10, p11 = a0 * b0, a0 * b1, a1 * b0, a1 * b1
    mid = (p00 >> _S32) + (p01 & _M32) + (p10 & _M32)
    return p11 + (p01 >> _S32) + (p10 >> _S32) + (mid >> _S32), (p00 & _M32) | (mid << _S32)


@njit(cache=True)
def next_uint64(rs: Any) -> Any:
    """pcg64_next64: one LCG step, the XSL-RR output of the new state."""
    hi, lo = rs[S_HI], rs[S_LO]
    phi, plo = _mul64(lo, _MULT_LO)
    phi = phi + lo * _MULT_HI + hi * _MULT_LO
    nlo = plo + rs[INC_LO]
    nhi = phi + rs[INC_HI] + (np.uint64(1) if nlo < plo else np.uint64(0))
    rs[S_HI], rs[S_LO] = nhi, nlo
    x = nhi ^ nlo
    rot = nhi >> np.uint64(58)
    return (x >> rot) | (x << ((np.uint64(64) - rot) & np.uint64(63)))


@njit(cache=True)
def next_uint32(rs: Any) -> Any:
    """pcg64_next32: the low half of a new output, its high half kept for the next call."""
    if rs[HAS_U32]:
        rs[HAS_U32] = 0
        return rs[U32]
    v = next_uint64(rs)
    rs[HAS_U32] = 1
    rs[U32] = v >> _S32
    return v & _M32


@njit(cache=True)
def random(rs: Any) -> float:
    """Generator.random(): a double in [0, 1) from the top 53 bits."""
    return float(next_uint64(rs) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def integers(rs: Any, n: int) -> int:
    """Generator.integers(n) for 1 <= n <= 2**32 (buffered_bounded_lemire_uint32)."""
    rng = np.uint64(n - 1)
    if rng == 0:
        return np.int64(0)
    if rng == _M32:
        return np.int64(next_uint32(rs))
    rng_excl = rng + np.uint64(1)
    m = next_uint32(rs) * rng_excl
    leftover = m & _M32
    if leftover < rng_excl:
        threshold = (_M32 - rng) % rng_excl
        while leftover < threshold:
            m = next_uint32(rs) * rng_excl
            leftover = m & _M32
    return np.int64(m >> _S32)


@njit(cache=True)
def zipf(rs: Any, a: float) -> int:
    """Generator.zipf(a), a > 1 (random_zipf, NumPy >= 2.1)."""
    am1 = a - 1.0
    b = 2.0**am1
    umin = _INT64_MAX ** (-am1)
    while True:
        u01 = random(rs)
        u = u01 * umin + (1.0 - u01)
        v = random(rs)
        x = np.floor(u ** (-1.0 / am1))
        if x > _INT64_MAX or x < 1.0:
            continue
        t = (1.0 + 1.0 / x) ** am1
        if v * x * (t - 1.0) / (b - 1.0) <= t / b:
            return np.int64(x)
