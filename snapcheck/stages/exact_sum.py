"""Exactly associative sums of particle masses: fixed-point integers on a scale set per snapshot.

Float addition is not associative, so the gas mass of a zone summed chunk by chunk depended on how
the snapshot was cut (at the 1e-15 level). Here every mass is first turned into an integer number
of quanta q, the same for every chunk of a snapshot: q = 2**(floor(log2 m_B) - 50) with m_B the
snapshot's particle mass (:func:`mass_quantum_exponent`). A mass is then a deterministic integer
(rounded to the nearest quantum: 2**-51 m_B, far below a float's relative precision at m_B), and
integer sums are exact, so a sum over any split of the particles, combined in any order, is the
same integer, and the float read from it (:meth:`ExactMass.to_float`) is the same float.

An integer is held as three int64 limbs of 31 bits, value = hi 2**62 + mid 2**31 + lo (in quanta):
a particle of up to 2**93 quanta (8.8e12 m_B) fits, and a bin can take 2**32 particles in one
partial before a limb could overflow; :meth:`ExactMass.__add__` carries the limbs back into range
after each combine, so a sum over any number of partials stays exact. The float read from a sum
is within 2 ulp of the exact value (two roundings), and a deterministic function of the integer.

Accuracy against a plain float sum: each mass moves by at most q/2, so a sum of n masses of
mean m moves by at most q/(2 m) relative (4.4e-16 for m = m_B), plus the float sum's own rounding.

Examples
--------
>>> import numpy as np
>>> m = np.array([1e5, 2.5e5, 0.1, 3e4])  # 0.1 Msun is 0.1 to within a quantum, 2**-34 Msun
>>> e = mass_quantum_exponent(1e5)
>>> whole = ExactMass.of_bins(np.array([0, 1, 1, 0]), m, 2, e)
>>> parts = ExactMass.of_bins(np.array([0, 1]), m[:2], 2, e) + ExactMass.of_bins(np.array([1, 0]), m[2:], 2, e)
>>> bool(np.array_equal(whole.limbs, parts.limbs)), whole.to_float().tolist()
(True, [130000.0, 250000.09999999998])
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from ..errors import InvalidParameterError

__all__ = ["ExactMass", "mass_quantum_exponent", "QUANTUM_BITS"]

QUANTUM_BITS = 50
"""A mass quantum is 2**-QUANTUM_BITS of the power of two at or below the particle mass m_B."""

_LIMB = 31
_MASK = (1 << _LIMB) - 1
_MAX_QUANTA = 2.0 ** (3 * _LIMB)


def mass_quantum_exponent(particle_mass_Msun: float) -> int:
    """log2 of the mass quantum [Msun] of a snapshot whose particle mass is ``particle_mass_Msun``.

    The same for every chunk of the snapshot (it depends on m_B only, not on the particles at hand).
    """
    m = float(particle_mass_Msun)
    if not (m > 0 and math.isfinite(m)):
        raise InvalidParameterError("particle_mass", particle_mass_Msun, "must be positive and finite for the mass sums")
    return int(math.floor(math.log2(m))) - QUANTUM_BITS


def _add_quanta(x, out, b):
    # the fixed-point limbs of x quanta (0 <= x < 2**93) added to bin b's; each step is exact
    hi = math.floor(x * 2.168404344971009e-19)  # x / 2**62; the floor of a double is exact
    r = x - hi * 4.611686018427388e18  # the low bits of x
    mid = math.floor(r * 4.656612873077393e-10)  # / 2**31
    lo = math.floor(r - mid * 2147483648.0 + 0.5)  # the nearest quantum (deterministic per value)
    out[b, 0] += np.int64(hi)
    out[b, 1] += np.int64(mid)
    out[b, 2] += np.int64(lo)


add_quanta = numba.njit(cache=True, nogil=True, inline="always")(_add_quanta)


def _accumulate(index, weights, n_bins, inv_q, out):
    # numba kernel: each weight added to its bin's limbs (index < 0 or >= n_bins: left out);
    # returns the count of weights too large for the three limbs (or not finite)
    too_large = 0
    for i in range(weights.shape[0]):
        b = index[i]
        if b < 0 or b >= n_bins:
            continue
        x = weights[i] * inv_q  # times a power of two: exact
        if not x < 9.903520314283042e27:  # 2**93 (NaN too)
            too_large += 1
            continue
        add_quanta(x, out, b)
    return too_large


def _accumulate_all(weights, inv_q, out):
    # numba kernel: every weight into bin 0 (a plain sum, without an index array)
    too_large = 0
    for i in range(weights.shape[0]):
        x = weights[i] * inv_q
        if not x < 9.903520314283042e27:
            too_large += 1
            continue
        add_quanta(x, out, 0)
    return too_large


accumulate_kernel = numba.njit(cache=True, nogil=True)(_accumulate)
accumulate_all_kernel = numba.njit(cache=True, nogil=True)(_accumulate_all)


def _normalise(limbs: np.ndarray) -> np.ndarray:
    """The unique limbs of the same integers with mid and lo in [0, 2**31) (carries moved up)."""
    out = np.array(limbs, dtype=np.int64, copy=True)
    carry = out[..., 2] >> _LIMB  # arithmetic shift: floor division by 2**31, negative values too
    out[..., 2] &= _MASK
    out[..., 1] += carry
    carry = out[..., 1] >> _LIMB
    out[..., 1] &= _MASK
    out[..., 0] += carry
    return out


@dataclass(frozen=True)
class ExactMass:
    """Masses per bin as exact fixed-point integers: ``limbs`` (..., 3) int64 in quanta of 2**``exponent`` Msun.

    ``a + b`` adds exactly (same exponent required) and is associative and commutative;
    :meth:`to_float` gives the masses [Msun] as float64, the same for the same integers.
    """

    limbs: np.ndarray = field(repr=False)
    exponent: int = 0

    @classmethod
    def zeros(cls, shape, exponent: int) -> ExactMass:
        """No mass in any of ``shape`` bins."""
        shape = (shape,) if isinstance(shape, (int, np.integer)) else tuple(shape)
        return cls(np.zeros((*shape, 3), np.int64), int(exponent))

    @classmethod
    def of_bins(cls, index, masses_Msun, n_bins: int, exponent: int) -> ExactMass:
        """Masses [Msun] summed per bin ``index`` (0..n_bins-1; other indices are left out), shape (n_bins,).

        ``index`` None puts every mass in bin 0.

        Raises
        ------
        InvalidParameterError
            A mass of 2**93 quanta or more (8.8e12 times the particle mass m_B that set the
            quantum): m_B itself must be wrong.
        """
        weights = np.ascontiguousarray(masses_Msun, dtype=np.float64).reshape(-1)
        out = np.zeros((int(n_bins), 3), np.int64)
        inv_q = math.ldexp(1.0, -int(exponent))
        if index is None:
            bad = accumulate_all_kernel(weights, inv_q, out)
        else:
            index = np.ascontiguousarray(index, dtype=np.int64).reshape(-1)
            if index.shape != weights.shape:
                raise ValueError(f"{index.size} bin indices for {weights.size} masses")
            bad = accumulate_kernel(index, weights, int(n_bins), inv_q, out)
        if bad:
            q = math.ldexp(1.0, int(exponent))
            raise InvalidParameterError("particle_mass", f"{q * 2.0 ** QUANTUM_BITS:.3g} Msun",
                                        f"{bad} gas masses are not finite or over {q * _MAX_QUANTA:.3g} Msun, "
                                        "8.8e12 times the particle mass; the particle mass (or --particle-mass) "
                                        "is wrong")
        return cls(_normalise(out), int(exponent))

    @classmethod
    def of_sum(cls, masses_Msun, exponent: int) -> ExactMass:
        """The sum of ``masses_Msun`` [Msun], shape ()."""
        one = cls.of_bins(None, masses_Msun, 1, exponent)
        return cls(one.limbs[0], one.exponent)

    def __add__(self, other: ExactMass) -> ExactMass:
        if self.exponent != other.exponent:
            raise ValueError(f"mass sums on different quanta (2**{self.exponent} and 2**{other.exponent} Msun): "
                             "partials of different snapshots")
        return ExactMass(_normalise(self.limbs + other.limbs), self.exponent)

    def to_float(self) -> np.ndarray:
        """The masses [Msun], float64 of the bins' shape: within 2 ulp of the exact sums."""
        n = _normalise(self.limbs).astype(np.float64)
        q = math.ldexp(1.0, self.exponent)
        return (n[..., 0] * 4.611686018427388e18 + (n[..., 1] * 2147483648.0 + n[..., 2])) * q

    def value(self) -> float:
        """The one mass [Msun] of a sum of shape ()."""
        return float(self.to_float())
