"""Figures of a fit (matplotlib, Agg backend; nothing is shown on screen).

* :func:`plot_observed_vs_fitted`: observed against fitted values per channel
  (log-log, 1:1 line), and the normalised residuals against the scattering angle.
* :func:`plot_image_panels`: observed image, fitted render, residual map (a photo fit).
* :func:`plot_corner`: corner plot of an MCMC chain (``corner`` package).
* :func:`plot_traces`: walker traces per parameter.

Every function writes a PNG atomically (:func:`fitting._files.atomic_path`) and returns its path.

Example:
    >>> plot_observed_vs_fitted(result, "out/observed_vs_fitted.png")   # doctest: +SKIP
"""

from __future__ import annotations

import pathlib

import numpy as np

from ._files import atomic_path

__all__ = ["plot_observed_vs_fitted", "plot_image_panels", "plot_corner", "plot_traces"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path) -> pathlib.Path:
    path = pathlib.Path(path)
    try:
        with atomic_path(path, ".png") as tmp:
            fig.savefig(tmp, dpi=110, bbox_inches="tight")
    finally:
        _pyplot().close(fig)
    return path


def plot_observed_vs_fitted(result, path, title: str | None = None) -> pathlib.Path:
    """Scatter of observed vs fitted values (per channel) and residual/sigma vs scattering angle."""
    plt = _pyplot()
    obs = result.fit_args.obs
    n = result.observation_info.n_rows_used
    y, f = result.observed, result.fitted
    w = np.asarray(obs.weight)[:n] > 0
    sig = np.asarray(obs.sigma)[:n]
    cosang = np.sum(np.asarray(obs.view_dirs)[:n] * np.asarray(obs.sun_dirs)[:n], axis=1)
    ang = np.degrees(np.arccos(np.clip(cosang, -1, 1)))
    names = list(result.observation_info.channel_names) or [f"ch{i}" for i in range(y.shape[1])]
    cmap = plt.get_cmap("viridis" if len(names) > 3 else "brg")
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4.2))
    for c, name in enumerate(names):
        m = w[:, c]
        if not m.any():
            continue
        col = cmap(c / max(len(names) - 1, 1))
        a1.scatter(f[m, c], y[m, c], s=4, alpha=0.5, color=col, label=name)
        a2.scatter(ang[m], (y[m, c] - f[m, c]) / sig[m, c], s=4, alpha=0.5, color=col)
    pos = y[w] > 0
    if pos.any():
        lo, hi = np.min(y[w][pos]), np.max(y[w][pos])
        a1.plot([lo, hi], [lo, hi], "k-", lw=0.8)
        a1.set_xscale("log")
        a1.set_yscale("log")
    a1.set_xlabel("fitted")
    a1.set_ylabel("observed")
    a1.legend(fontsize=6, markerscale=3, ncol=2)
    a2.axhline(0, color="k", lw=0.8)
    a2.set_xlabel("scattering angle (deg)")
    a2.set_ylabel("(observed - fitted) / sigma")
    fig.suptitle(title or f"{result.status}; free {', '.join(result.free)}")
    return _save(fig, path)


def _tonemap(img: np.ndarray, scale: float) -> np.ndarray:
    import atmos_jax

    return atmos_jax.encode_srgb(np.nan_to_num(img) * scale)


def plot_image_panels(observed, fitted, residual, path, used_mask=None) -> pathlib.Path:
    """Observed | fitted | residual/sigma (masked pixels grey) for a photo fit."""
    plt = _pyplot()
    import atmos_jax

    k = atmos_jax.auto_exposure(observed, used_mask)
    fig, ax = plt.subplots(1, 3, figsize=(12, 4.2))
    ax[0].imshow(_tonemap(observed, k))
    ax[0].set_title("observed")
    ax[1].imshow(_tonemap(fitted, k))
    ax[1].set_title("fitted (same exposure)")
    res = np.where(used_mask, residual, np.nan) if used_mask is not None else residual
    im = ax[2].imshow(res, cmap="RdBu_r", vmin=-4, vmax=4)
    ax[2].set_title("mean residual / sigma (used pixels)")
    fig.colorbar(im, ax=ax[2], fraction=0.046)
    for a in ax:
        a.set_axis_off()
    return _save(fig, path)


def plot_corner(samples: np.ndarray, names, path, truths=None) -> pathlib.Path:
    """Corner plot of (S, n) posterior samples in physical units."""
    _pyplot()
    import corner

    fig = corner.corner(np.asarray(samples), labels=list(names), truths=truths, quantiles=[0.16, 0.5, 0.84],
                        show_titles=True, title_fmt=".4g")
    return _save(fig, path)


def plot_traces(chain: np.ndarray, names, path) -> pathlib.Path:
    """Walker traces of a (steps, walkers, n) chain."""
    plt = _pyplot()
    chain = np.asarray(chain)
    n = chain.shape[2]
    fig, ax = plt.subplots(n, 1, figsize=(8, 1.8 * n + 0.5), sharex=True, squeeze=False)
    for i in range(n):
        ax[i, 0].plot(chain[:, :, i], color="k", alpha=0.25, lw=0.5)
        ax[i, 0].set_ylabel(list(names)[i])
    ax[-1, 0].set_xlabel("step")
    return _save(fig, path)
