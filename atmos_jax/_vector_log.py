"""The natural logarithm from arithmetic that vectorises on CPU (float64).

XLA's CPU backend lowers a float32 ``log`` to an inlined polynomial, but a float64 ``log`` to a
call of the C library's scalar routine per element: about 10 ns an element on the 2-core VM of
``env``, 7.5x its float64 ``exp`` and 13x its float32 ``log`` (ad hoc, 2**20 elements). The
view-node map takes two logs per node and pixel, so in a float64 fit they were about a third of
the forward model's time. :func:`vector_log` computes the same function from integer and
floating-point arithmetic that XLA vectorises.
"""

from __future__ import annotations

from decimal import Decimal, getcontext

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

__all__ = ["vector_log"]


def _ln2_split() -> tuple[float, float]:
    """``ln 2 = hi + lo`` with ``hi`` ending in 32 zero bits, so that ``k * hi`` is exact for
    ``|k| < 2**21``; ``lo`` to full float64 precision."""
    getcontext().prec = 40
    ln2 = Decimal(2).ln()
    hi_bits = np.array(float(ln2)).view(np.int64) & ~np.int64(0xFFFFFFFF)
    hi = float(hi_bits.view(np.float64))
    return hi, float(ln2 - Decimal(hi))


_LN2_HI, _LN2_LO = _ln2_split()
#: bit pattern of sqrt(1/2): subtracting it moves the mantissa's range to [sqrt(1/2), sqrt(2))
_SQRT_HALF_BITS = int(np.array(np.sqrt(0.5)).view(np.int64))
#: 2 atanh(s) = 2 s + s R(s^2), R(z) = sum_k 2 z^k / (2k + 1); ten terms leave < 1e-18 relative at
#: |s| <= (sqrt 2 - 1) / (sqrt 2 + 1), the largest |s| the reduction gives
_ATANH_COEFFS = tuple(2.0 / (2 * k + 1) for k in range(1, 11))
_SUBNORMAL_SCALE_EXP = 54


def _log_float64(x):
    """``log x`` for a float64 array: ``x = 2**k z`` with ``z`` in [sqrt(1/2), sqrt(2)), then
    ``log z = log(1 + f) = f - (f^2/2 - s (f^2/2 + R(s^2)))`` with ``s = f / (2 + f)``, and
    ``log x = k ln 2 + log z`` with ``ln 2`` in two parts. Subnormal ``x`` are scaled by 2**54
    first; 0 gives -inf, negative and NaN inputs NaN, +inf itself."""
    tiny = np.finfo(np.float64).tiny
    subnormal = x < tiny
    xs = jnp.where(subnormal, x * 2.0**_SUBNORMAL_SCALE_EXP, x)
    bits = jax.lax.bitcast_convert_type(xs, jnp.int64)
    k = jax.lax.shift_right_arithmetic(bits - _SQRT_HALF_BITS, jnp.int64(52))
    z = jax.lax.bitcast_convert_type(bits - jax.lax.shift_left(k, jnp.int64(52)), jnp.float64)
    f = z - 1.0
    s = f / (2.0 + f)
    s2 = s * s
    acc = _ATANH_COEFFS[-1]
    for c in _ATANH_COEFFS[-2::-1]:
        acc = acc * s2 + c
    r = s2 * acc
    half_f2 = 0.5 * f * f
    kf = (k - jnp.where(subnormal, _SUBNORMAL_SCALE_EXP, 0)).astype(jnp.float64)
    log_x = kf * _LN2_HI + ((f - (half_f2 - s * (half_f2 + r))) + kf * _LN2_LO)
    finite_positive = (x > 0) & (x < np.inf)
    return jnp.where(finite_positive, log_x, jnp.where(x == 0, -np.inf, jnp.where(x > 0, x, np.nan)))


@jax.custom_jvp
def _log_float64_differentiable(x):
    return _log_float64(x)


@_log_float64_differentiable.defjvp
def _log_float64_jvp(primals, tangents):
    (x,), (t,) = primals, tangents
    # the primal through the differentiable function itself, so that derivatives of every order are right
    return _log_float64_differentiable(x), t / x


def vector_log(x: Float[ArrayLike, "..."]) -> Float[Array, "..."]:
    """The natural logarithm (dimensionless), as ``jnp.log``, but vectorised on CPU in float64.

    float64: range reduction on the bits and a polynomial in ``s = (z - 1) / (z + 1)``, within
    1 ulp of numpy's ``log`` and 1.2 ulp of the exact value for normal inputs (tests/atmos_jax/
    test_vector_log.py); 3.5-5x faster than XLA's float64 ``log`` for 2**20 elements on CPU (ad hoc,
    the 2-core VM). Subnormal inputs as XLA treats them (flushed to zero on CPU; scaled into the normal
    range where a platform keeps them).
    Other dtypes: ``jnp.log`` itself (XLA's float32 ``log`` is already a vectorised polynomial).
    Edges as ``jnp.log``: ``log 0 = -inf``, ``log x = NaN`` for ``x < 0``, ``log inf = inf``; the
    derivative is ``1 / x``.

    Example:
        >>> import numpy as np
        >>> bool(np.isclose(float(vector_log(np.float64(10.0))), np.log(10.0), rtol=1e-15))
        True
    """
    x = jnp.asarray(x)
    if x.dtype != jnp.float64:
        return jnp.log(x)
    return _log_float64_differentiable(x)
