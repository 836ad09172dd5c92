"""Bilinear lookup in a table of rows flattened row-major: each point's four neighbours from two gathers.

The sky-view table (``_skyview``) and the multiple-scattering field at views (``_sos_views``) both look
their points up this way. A gather of two neighbouring entries per row (``dynamic_slice`` of 2 rows) is
what XLA's CPU gathers, which fetch element by element, run fastest; the callers compute the corners,
the weights and the table into buffers of their own first (``_fusion.computed_once``), since a producer
fused into a gather is recomputed for every gathered element.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, Int

__all__ = ["bilinear_lookup"]


def bilinear_lookup(table: Float[Array, "N W"], corner: Int[Array, " P"], row_stride: int,
                    t_row: Float[Array, "P 1"], t_col: Float[Array, "P 1"]) -> Float[Array, "P W"]:
    """Bilinear interpolation of the ``W`` values of ``table`` (a (rows, columns) grid flattened row-major
    into ``N`` entries of ``W`` values each; units of ``table``).

    ``corner``: each point's lower corner (flat index ``row * row_stride + column``; the corner's row and
    column must both have a successor); ``t_row``, ``t_col``: its weights toward the next row and the next
    column, in [0, 1].

    Example:
        >>> grid = jnp.arange(6.0).reshape(6, 1)  # 2 rows x 3 columns, one value each
        >>> bilinear_lookup(grid, jnp.array([1]), 3, jnp.array([[0.5]]), jnp.array([[0.5]])).tolist()
        [[3.0]]
    """
    width = table.shape[1]
    pair = jax.vmap(lambda i: jax.lax.dynamic_slice(table, (i, jnp.zeros_like(i)), (2, width)))  # entries i, i + 1
    lo, hi = pair(corner), pair(corner + row_stride)
    return ((lo[:, 0] * (1 - t_col) + lo[:, 1] * t_col) * (1 - t_row)
            + (hi[:, 0] * (1 - t_col) + hi[:, 1] * t_col) * t_row)
