"""Exact, fast sampling of small integer-valued distributions from a ``np.random.Generator``.

Every noise fault here produces a uint8 output whose distribution, given the clean value, is a
discrete distribution over at most a few thousand integers. Drawing a float normal or Poisson
sample per channel value costs 8-50 ns on one core (8-45 ms per 480x640x3 frame); instead:

1. Draw ``b`` uniform random bits per value (``rng.bytes``, 2 bytes each): bin ``u`` covers
   ``U in [u/2^b, (u+1)/2^b)``.
2. A precomputed table maps each bin to its inverse-CDF value, which is exact wherever no CDF
   step falls strictly inside the bin. The few bins that straddle a step (at most one per
   support value) hold a sentinel.
3. Values that landed in a straddling bin draw a float64 ``r ~ U(0, 1)`` and are resolved
   exactly by ``searchsorted(cdf, (u + r) / 2^b)``.

The result is distributed exactly as the requested CDF (to float64 precision): the table is an
acceleration, not an approximation. Tables are cached per parameter value.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SENTINEL_1D = -32768  # int16 table entry: "this bin straddles a CDF step: resolve exactly"
BITS_1D = 16  # one table shared by every value: 65536 bins, 128 KiB
BITS_2D = 12  # one table row per clean value 0..255: 256 x 4096 bins, 2 MiB (stays in cache)
_WALK_PASSES = 3  # straddling bins: step through the CDF this often, then binary search


def uniform_bits(rng: np.random.Generator, shape: tuple[int, ...], bits: int) -> np.ndarray:
    """Uniform integers in ``[0, 2^bits)`` (bits <= 16) as uint16, 2 random bytes each."""
    n = int(np.prod(shape))
    u = np.frombuffer(rng.bytes(2 * n), dtype="<u2").reshape(shape)
    if bits < 16:
        u = u >> np.uint16(16 - bits)
    return u


def _bin_table(cdf: np.ndarray, bits: int) -> tuple[np.ndarray, np.ndarray]:
    """Per bin: the index of its inverse-CDF value, and whether a CDF step is inside it.

    Bin ``u`` maps to the smallest ``i`` with ``cdf[i] > u / 2^bits``; ``counts[i]`` is the
    number of bins ``u < cdf[i] * 2^bits``. A step ``cdf[i] * 2^bits`` that is not an integer
    lies strictly inside bin ``floor(cdf[i] * 2^bits)``: that bin straddles.
    """
    n = 1 << bits
    x = np.clip(cdf, 0.0, 1.0) * n
    counts = np.minimum(np.ceil(x).astype(np.int64), n)
    counts[-1] = n
    counts = np.maximum.accumulate(counts)
    index = np.repeat(np.arange(cdf.size, dtype=np.int32), np.diff(counts, prepend=0))
    straddle = np.zeros(n, dtype=bool)
    inner = (x[:-1] != np.floor(x[:-1])) & (x[:-1] < n)
    straddle[np.floor(x[:-1][inner]).astype(np.int64)] = True
    return index, straddle


@dataclass(frozen=True)
class Discrete1D:
    """A distribution over ``values`` (sorted ints) with ``cdf`` (P(X <= values[i]))."""

    values: np.ndarray  # (n,) int
    cdf: np.ndarray  # (n,) float64, nondecreasing, cdf[-1] == 1
    table: np.ndarray  # (2^BITS_1D,) int16 value per bin, or SENTINEL_1D

    @staticmethod
    def build(values: np.ndarray, cdf: np.ndarray) -> Discrete1D:
        cdf = np.asarray(cdf, dtype=np.float64).copy()
        cdf[-1] = 1.0
        index, straddle = _bin_table(cdf, BITS_1D)
        vals = np.asarray(values, dtype=np.int64)
        if vals.min() <= SENTINEL_1D or vals.max() > np.iinfo(np.int16).max:
            raise ValueError("Discrete1D values must lie in (-32768, 32767]")
        table = np.where(straddle, SENTINEL_1D, vals[index]).astype(np.int16)
        return Discrete1D(vals, cdf, table)

    def sample(self, rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
        """Samples of shape ``shape`` as int16."""
        u = uniform_bits(rng, shape, BITS_1D)
        out = np.take(self.table, u)
        bad = np.flatnonzero(out == SENTINEL_1D)
        if bad.size:
            flat = out.reshape(-1)
            uu = (u.reshape(-1)[bad] + rng.random(bad.size)) / float(1 << BITS_1D)
            j = np.minimum(np.searchsorted(self.cdf, uu, side="right"), self.cdf.size - 1)
            flat[bad] = self.values[j]
        return out


@dataclass(frozen=True)
class PerValue:
    """Output distribution over 0..255 given the clean value 0..255: ``cdf[v, j] = P(out<=j|v)``."""

    cdf: np.ndarray  # (256*256,) float64: row v is P(out <= j | v), j = 0..255, ending at 1
    cdf_offset: np.ndarray  # (256*256,) cdf + v: one nondecreasing array for searchsorted
    table: np.ndarray  # (256 * 2^BITS_2D,) int16 output per (v, bin); -1 - j0 if it straddles

    @staticmethod
    def build(cdf: np.ndarray) -> PerValue:
        cdf = np.asarray(cdf, dtype=np.float64).copy()
        if cdf.shape != (256, 256):
            raise ValueError(f"PerValue cdf must be (256, 256), got {cdf.shape}")
        cdf[:, -1] = 1.0
        cdf = np.maximum.accumulate(np.clip(cdf, 0.0, 1.0), axis=1)
        rows = []
        for row in cdf:
            index, straddle = _bin_table(row, BITS_2D)
            # A straddling bin stores -1 - j0, j0 = its smallest candidate output.
            rows.append(np.where(straddle, -1 - index, index))
        table = np.concatenate(rows).astype(np.int16)
        offset = (cdf + np.arange(256, dtype=np.float64)[:, None]).reshape(-1)
        return PerValue(cdf.reshape(-1), offset, table)

    def sample(self, rng: np.random.Generator, image: np.ndarray) -> np.ndarray:
        """A uint8 array shaped like ``image``: one output drawn per value of ``image``."""
        u = uniform_bits(rng, image.shape, BITS_2D)
        idx = image.astype(np.uint32)
        idx <<= np.uint32(BITS_2D)
        idx |= u
        out = np.take(self.table, idx)
        bad = np.flatnonzero(out < 0)
        if bad.size:
            flat = out.reshape(-1)
            uu = (u.reshape(-1)[bad] + rng.random(bad.size)) / float(1 << BITS_2D)
            v = image.reshape(-1)[bad].astype(np.int64)
            j = -1 - flat[bad].astype(np.int64)  # smallest candidate; answer: first cdf > uu
            active = np.arange(bad.size)
            for _ in range(_WALK_PASSES):  # most straddling bins hold one or two CDF steps
                step = self.cdf[v[active] * 256 + j[active]] <= uu[active]
                active = active[step]
                if not active.size:
                    break
                j[active] += 1
            if active.size:  # bins deep in a tail hold many tiny steps: binary search
                pos = np.searchsorted(self.cdf_offset, v[active] + uu[active], side="right")
                j[active] = pos - v[active] * 256
            flat[bad] = np.clip(j, 0, 255)
        return out.astype(np.uint8)
