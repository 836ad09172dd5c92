"""Guarded elementary functions: finite values *and* gradients at domain edges.

Each function uses the double-``where`` trick: the unsafe branch is fed a safe
dummy argument wherever it is not selected, so neither its value nor its
derivative can produce ``inf`` or ``NaN`` that would leak through the gradient.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._vector_log import vector_log

__all__ = [
    "safe_sqrt",
    "safe_div",
    "safe_log",
    "safe_arccos",
    "arcsin_unit",
    "safe_pow",
    "one_minus_exp_over_x",
    "log_one_minus",
    "tiny_for",
    "float_array",
    "sum_leading",
    "dot3",
]


def float_array(x: ArrayLike) -> Array:
    """``x`` as a JAX array of floating dtype: floating inputs keep theirs (float32 stays float32
    under x64), others (ints, bools, Python numbers) become the default float.

    Example:
        >>> float_array(2).dtype == jnp.result_type(float)
        True
    """
    x = jnp.asarray(x)
    return x if jnp.issubdtype(x.dtype, jnp.floating) else x.astype(jnp.result_type(float))


def sum_leading(x: Float[Array, "n ..."]) -> Float[Array, "..."]:
    """Sum over the leading axis by pairwise halving (elementwise adds; units of ``x``).

    XLA's CPU reduction of a short middle/leading axis (``jnp.sum(x, axis=1)``
    of a ``(B, n, P)`` array) runs about 50x slower than the same sum written
    as ``log2(n)`` elementwise additions of contiguous halves, which fuse with
    the producer and vectorise over the pixels.

    Example:
        >>> float(sum_leading(jnp.arange(5.0)))
        10.0
    """
    while x.shape[0] > 1:
        m = x.shape[0]
        h = m // 2
        y = x[:h] + x[h : 2 * h]
        x = y if m % 2 == 0 else jnp.concatenate([y, x[2 * h :]], axis=0)
    return x[0]


def dot3(v: Float[Array, "... 3"], d: Float[Array, "3"]) -> Float[Array, "..."]:
    """``v @ d`` for (..., 3) vectors ``v`` and one (3,) vector ``d``, as three products summed (units of
    ``v`` times ``d``; e.g. the cosines of the angles between view directions and the sun).

    XLA on CPU hands a (P, 3) x (3,) dot to a library call, a pass of its own over the directions; the
    elementwise sum fuses with their producer and consumers (ad hoc, 512 x 512 float32: 1.1 ms of dots per
    frame in the default model).

    Example:
        >>> float(dot3(jnp.array([[0.0, 0.6, 0.8]]), jnp.array([0.0, 0.0, 1.0]))[0])
        0.8
    """
    d = jnp.asarray(d, v.dtype)
    return v[..., 0] * d[0] + v[..., 1] * d[1] + v[..., 2] * d[2]


def tiny_for(x: ArrayLike) -> float:
    """A small positive number suited to the dtype of ``x`` (about 1e3 ulps of 1)."""
    return float(jnp.finfo(jnp.result_type(x, float)).eps) * 1e3


def safe_sqrt(x: Float[ArrayLike, "..."], eps: float = 0.0) -> Float[Array, "..."]:
    """``sqrt(max(x, eps))`` with a finite gradient at and below ``eps``.

    Example:
        >>> float(safe_sqrt(-1.0))
        0.0
    """
    x = jnp.asarray(x)
    ok = x > eps
    xs = jnp.where(ok, x, 1.0)
    return jnp.where(ok, jnp.sqrt(xs), jnp.sqrt(jnp.maximum(eps, 0.0)) * jnp.ones_like(x))


def safe_div(num: Float[ArrayLike, "..."], den: Float[ArrayLike, "..."], fallback: float = 0.0) -> Float[Array, "..."]:
    """``num / den`` where ``den != 0``, ``fallback`` elsewhere; gradients finite."""
    den = jnp.asarray(den)
    ok = den != 0
    ds = jnp.where(ok, den, 1.0)
    return jnp.where(ok, num / ds, fallback)


def safe_log(x: Float[ArrayLike, "..."], floor: float | None = None) -> Float[Array, "..."]:
    """``log(max(x, floor))`` with a finite gradient; ``floor`` defaults to the dtype's tiny."""
    x = jnp.asarray(x)
    f = tiny_for(x) if floor is None else floor
    ok = x > f
    xs = jnp.where(ok, x, 1.0)
    return jnp.where(ok, vector_log(xs), jnp.log(f) * jnp.ones_like(x))


def safe_arccos(x: Float[ArrayLike, "..."]) -> Float[Array, "..."]:
    """``arccos(clip(x, -1, 1))`` whose derivative stays finite at |x| = 1.

    Near the ends the derivative ``-1/sqrt(1-x^2)`` is replaced by the value of
    the clipped branch (zero slope), which is the limit a caller can use.
    """
    x = jnp.asarray(x)
    lim = 1.0 - tiny_for(x)
    inside = jnp.abs(x) < lim
    xs = jnp.where(inside, x, 0.0)
    return jnp.where(inside, jnp.arccos(xs), jnp.arccos(jnp.clip(jax.lax.stop_gradient(x), -1.0, 1.0)))


def safe_pow(base: Float[ArrayLike, "..."], exponent: Float[ArrayLike, "..."]) -> Float[Array, "..."]:
    """``base ** exponent`` for ``base > 0`` computed as ``exp(exponent * log(base))``; 0 for base <= 0."""
    base = jnp.asarray(base)
    ok = base > 0
    bs = jnp.where(ok, base, 1.0)
    return jnp.where(ok, jnp.exp(exponent * jnp.log(bs)), 0.0)


#: Abramowitz & Stegun 4.4.46: ``arcsin x = pi/2 - sqrt(1 - x) sum_k a_k x^k`` on [0, 1], |error| <= 2e-8
_ARCSIN_COEFFS = (1.5707963050, -0.2145988016, 0.0889789874, -0.0501743046, 0.0308918810, -0.0170881256,
                  0.0066700901, -0.0012624911)


def arcsin_unit(x: Float[ArrayLike, "..."]) -> Float[Array, "..."]:
    """``arcsin(clip(x, 0, 1))`` in rad from a polynomial (Abramowitz & Stegun 4.4.46, error <= 2e-8 rad;
    3e-7 in float32), for coordinates such as a view's elevation where XLA's ``arcsin`` costs about 20x
    more on CPU (7.6 against 0.35 ms for 512 x 512 float32). Finite gradient at 1 (:func:`safe_sqrt`),
    where the exact one is infinite.

    Example:
        >>> round(float(arcsin_unit(0.5)), 6)
        0.523599
    """
    x = jnp.clip(jnp.asarray(x), 0.0, 1.0)
    acc = _ARCSIN_COEFFS[-1]
    for a in _ARCSIN_COEFFS[-2::-1]:
        acc = acc * x + a
    return 0.5 * np.pi - safe_sqrt(1.0 - x) * acc


def one_minus_exp_over_x(x: Float[ArrayLike, "..."]) -> Float[Array, "..."]:
    """``(1 - exp(-x)) / x``, stable for x -> 0 (series ``1 - x/2 + x^2/6 - x^3/24``).

    Uses ``-expm1(-x) / x`` away from zero and the Taylor series near it, with the
    double-where trick so the gradient is finite at x = 0.

    Example:
        >>> float(one_minus_exp_over_x(0.0))
        1.0
    """
    x = jnp.asarray(x)
    small = jnp.abs(x) < 1e-3
    xs = jnp.where(small, 1.0, x)
    series = 1.0 - x / 2.0 + x * x / 6.0 - x * x * x / 24.0
    return jnp.where(small, series, -jnp.expm1(-xs) / xs)


def log_one_minus(y: Float[ArrayLike, "..."]) -> Float[Array, "..."]:
    """``log(1 - y)`` for ``y < 1`` to the accuracy of ``log1p(-y)`` at the cost of one ``log`` (dimensionless).

    ``u = 1 - y`` is rounded; its rounding error ``e = (1 - u) - y`` is exact (Sterbenz), so
    ``log(1 - y) = log(u + e) = log(u) + e / u + O(e^2)``, and ``e / u`` is taken as ``e (1 + y)``
    (``e`` matters only where ``y`` is small). Relative error below 2e-7 in float32 and 3e-16 in
    float64 over ``y`` in [1e-12, 0.98] (tests/atmos_jax/test_numerics.py, under jit, so a
    compiler that simplified ``(1 - u) - y`` to 0 would fail it). XLA on CPU lowers ``log1p`` to
    about twice the work of ``log`` (and float64 ``log`` to a scalar call, hence :func:`vector_log`): the view-node map's two ``log1p`` per node were a sixth of the
    default spherical kernel's time (ad hoc, 512 x 512 RGB float32, this session's 2-core VM).
    ``y = 1`` gives ``-inf``, as ``log1p(-1)``.

    Example:
        >>> round(float(log_one_minus(jnp.float32(1e-9))) * 1e9, 6)
        -1.0
    """
    y = jnp.asarray(y)
    u = 1.0 - y
    rounding = (1.0 - u) - y
    return vector_log(u) + rounding * (1.0 + y)
