"""The node sums of the view-ray quadrature: ``sum_n w T`` per band, with a JVP that reuses them.

``T = exp(-min(ext_r tau_r + ext_m tau_m, 80))`` at the view nodes; the sums come in the two
species' weights (Rayleigh, aerosol). Their custom JVP takes extinction tangents through the
moments ``sum_n w T tau_i``, so a fit's Jacobian costs (bands, pixels) work per parameter.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ._fusion import computed_once
from ._numerics import sum_leading

__all__ = ["band_sums", "band_sums_buffered"]

#: the optical depth at which the transmittance's exponent is clamped (``exp(-80)`` ~ 2e-35)
_TAU_CLAMP = 80.0


def _transmittance(ext_r, ext_m, tau_r, tau_m):
    tau = ext_r[None, :, None] * tau_r[:, None, :] + ext_m[None, :, None] * tau_m[:, None, :]  # (n, B, P)
    return tau, jnp.exp(-jnp.minimum(tau, _TAU_CLAMP))


def _unclamped(ext_r, ext_m, tau_r, tau_m):
    """(n, B, P) where the exponent is below the clamp: there, and only there, ``T`` depends on ``tau``."""
    return _transmittance(ext_r, ext_m, tau_r, tau_m)[0] < _TAU_CLAMP


@jax.custom_jvp
def band_sums(ext_r, ext_m, wr, wm, tau_r, tau_m):
    """``(sum_n wr T, sum_n wm T)``, (B, P) each, with ``T = exp(-min(ext_r tau_r + ext_m tau_m, 80))`` at the
    nodes: ``ext_*`` (B,) extinction coefficients (1/m), ``w*`` (n, P) density-weighted quadrature weights (m),
    ``tau_*`` (n, P) columns (m) of the two species.

    Its JVP (symbolic zeros skipped) takes an extinction tangent through the moments ``sum_n w T tau_i``,
    computed once for any number of tangents: a fit's Jacobian (view nodes frozen, so ``w`` and ``tau``
    have none) then costs (B, P) work per parameter instead of (n, B, P). jax.jacfwd of the 5-parameter
    64 x 64 x 3 float64 benchmark: 4.17 against 4.48 ms for plain autodiff, Jacobians equal to 2e-16
    (ad hoc, the module patched, alternating in one process).
    """
    return _weighted_node_sums(wr, wm, _transmittance(ext_r, ext_m, tau_r, tau_m)[1])


def _weighted_node_sums(wr, wm, trans):
    """``(sum_n wr T, sum_n wm T)`` for (n, P) weights and the (n, B, P) transmittance ``T``."""
    return sum_leading(wr[:, None, :] * trans), sum_leading(wm[:, None, :] * trans)


def _is_zero(t):
    return isinstance(t, jax.custom_derivatives.SymbolicZero)


def _sums_and_moments(ext_r, ext_m, wr, wm, tau_r, tau_m, trans, *columns):
    """The node sums ``(sum_n wr T, sum_n wm T)`` and, per (n, P) column ``tau_i`` of ``columns``, the moments
    ``(sum_n wr T tau_i, sum_n wm T tau_i)`` (``tau_i`` taken as 0 where the exponent is clamped)."""
    live = _unclamped(ext_r, ext_m, tau_r, tau_m)
    wr_t, wm_t = wr[:, None, :] * trans, wm[:, None, :] * trans
    moments = []
    for tau_i in columns:
        ti = jnp.where(live, tau_i[:, None, :], 0.0)
        moments.append((sum_leading(wr_t * ti), sum_leading(wm_t * ti)))
    return (sum_leading(wr_t), sum_leading(wm_t)), tuple(moments)


def _node_sums_jvp(primals, tangents, key=None):
    """The JVP of :func:`band_sums` (and, with its ``key``, of :func:`band_sums_buffered`: the transmittance, then
    the sums and moments, each computed into buffers of their own)."""
    ext_r, ext_m, wr, wm, tau_r, tau_m = primals
    d_er, d_em, d_wr, d_wm, d_tr, d_tm = tangents

    def once(fn, operands):
        # into buffers where a key is given: the transmittance as the primal computes it; and under jax.jacfwd the
        # sums and moments are one (B, P) array each for every tangent, but XLA fused them into the tangents'
        # (n_params, B, P) products and computed them once per parameter (ad hoc, the 5-parameter 64 x 64 x 3
        # float64 benchmark: that fusion was 1.9 of the Jacobian's 3.7 ms)
        return fn(*operands) if key is None else computed_once(fn, operands, key)

    trans = once(lambda *a: _transmittance(*a)[1], (ext_r, ext_m, tau_r, tau_m))
    extinction = [(d_e, tau_i) for d_e, tau_i in ((d_er, tau_r), (d_em, tau_m)) if not _is_zero(d_e)]
    out, moments = once(_sums_and_moments, primals + (trans,) + tuple(tau_i for _, tau_i in extinction))
    t_r = jnp.zeros_like(out[0])
    t_m = jnp.zeros_like(out[1])
    for (d_e, _), (m_r, m_m) in zip(extinction, moments):  # sum_n w T tau_i, once for any number of tangents
        t_r = t_r - d_e[:, None] * m_r
        t_m = t_m - d_e[:, None] * m_m
    if not _is_zero(d_wr):
        t_r = t_r + sum_leading(d_wr[:, None, :] * trans)
    if not _is_zero(d_wm):
        t_m = t_m + sum_leading(d_wm[:, None, :] * trans)
    if not (_is_zero(d_tr) and _is_zero(d_tm)):
        d_tau = 0.0
        if not _is_zero(d_tr):
            d_tau = d_tau + ext_r[None, :, None] * d_tr[:, None, :]
        if not _is_zero(d_tm):
            d_tau = d_tau + ext_m[None, :, None] * d_tm[:, None, :]
        d_tau = jnp.where(_unclamped(ext_r, ext_m, tau_r, tau_m), d_tau, 0.0) * trans
        t_r = t_r - sum_leading(wr[:, None, :] * d_tau)
        t_m = t_m - sum_leading(wm[:, None, :] * d_tau)
    return out, (t_r, t_m)


band_sums.defjvp(_node_sums_jvp, symbolic_zeros=True)


@jax.custom_jvp
def band_sums_buffered(ext_r, ext_m, wr, wm, tau_r, tau_m, key):
    """:func:`band_sums` with the transmittance computed into a buffer of its own (``_fusion.computed_once``;
    ``key``: a traced scalar that stays unbatched under ``vmap`` over parameters, e.g. the sun's cosine).

    XLA on CPU sometimes fused the ``exp`` into the node sums (in the spherical kernel at 2-6 nodes, and
    with 16 bands), and that loop ran unvectorised, 3-5x slower. Same values and JVP as ``band_sums``.
    """
    trans = computed_once(lambda *a: _transmittance(*a)[1], (ext_r, ext_m, tau_r, tau_m), key)
    return _weighted_node_sums(wr, wm, trans)


band_sums_buffered.defjvp(lambda primals, tangents: _node_sums_jvp(primals[:6], tangents[:6], primals[6]),
                          symbolic_zeros=True)
