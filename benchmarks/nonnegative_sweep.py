"""Random draws over the fitting box: negative or non-finite radiance and gradients per configuration.

    python -m benchmarks.nonnegative_sweep [--draws 10000] [--quick] [--configs default,sos]

Each draw takes every fittable parameter uniformly inside ``fitting.BOUNDS``
(AOD(550) log-uniform 0.001 ... 3 mapped to ``c``; v, K, p_n, g, aerosol_ssa,
ground_albedo uniform), a sun zenith uniform in 0 ... 85 deg and ``--views`` view
directions biased to the horizon (elevation ``90 u^3`` deg, azimuth uniform relative to
the sun), and evaluates ``atmos_jax.sky_radiance`` (RGB, what ``render_directions``
computes per chunk) and ``jax.grad`` of its sum with respect to the ``Params`` pytree.
Then the box corners (2^7 = 128 of them) times suns at zenith 0, 30, 60, 80, 85, 88, 90,
92 and 95 deg (beyond 90: sun below the horizon). Configurations: ``default``
(``Model()``, spherical single scattering), ``plane-parallel``, ``sos-fast`` and ``sos``
(spherical, multiple scattering); float32 and float64. One jitted, vmapped function per
configuration and dtype runs over batches of ``--batch`` draws.

``--g-accuracy`` instead measures the multiple-scattering error per g against a converged SOS
(``sos:16,32,32,32,91``; at g 0.95, AOD 1.5, sun 80 deg within 6 % of a 24-stream, 48-mode run
more than 15 deg from the sun, 12 % at it): where ``atmos_jax._params.G_MIN ... G_MAX``
(-0.8 ... 0.95) come from. Max / RMS over the dome of ``|MS - MS_ref| / sky`` (49 s):

| g | sos-fast, AOD 0.2 / 0.5 / 1.5, max | sos, AOD 0.2 / 0.5 / 1.5, max | sos, RMS |
|---|---|---|---|
| -0.95 | 847 / 395 / 190 % | 812 / 202 / 207 % | 67 / 35 / 28 % |
| -0.90 | 96 / 125 / 62 % | 70 / 48 / 23 % | 9.5 / 9.0 / 4.1 % |
| -0.85 | 45 / 70 / 28 % | 16 / 16 / 6.8 % | 2.1 / 3.2 / 1.3 % |
| -0.80 | 21 / 35 / 15 % | 3.8 / 5.2 / 2.6 % | 0.6 / 1.3 / 0.7 % |
| -0.50 | 2.5 / 3.1 / 5.4 % | 1.6 / 1.2 / 0.6 % | 0.4 / 0.4 / 0.3 % |
| 0.00 | 0.9 / 1.2 / 2.7 % | 0.6 / 0.5 / 0.5 % | 0.2 / 0.2 / 0.2 % |
| 0.80 | 9.4 / 35 / 22 % | 2.6 / 9.1 / 4.3 % | 0.9 / 2.6 / 1.0 % |
| 0.90 | 22 / 65 / 67 % | 9.0 / 45 / 35 % | 3.6 / 13 / 6.8 % |
| 0.95 | 32 / 78 / 135 % | 18 / 70 / 117 % | 7.1 / 22 / 26 % |
| 0.98 | 43 / 79 / 128 % | 27 / 59 / 245 % | 11 / 21 / 57 % |

(suns 40 / 70 / 80 deg with AOD 0.2 / 0.5 / 1.5; v 3.3, ssa 0.9, albedo 0.1.)

Results, 2-core VM (shared, load 2-4), ``python -m benchmarks.nonnegative_sweep --draws 10000``
(16 views per draw; run per configuration, 18.5 min in all; s includes the compile):

| config | dtype | set | draws | negative values | non-finite values | non-finite gradients | min radiance | s |
|---|---|---|---|---|---|---|---|---|
| default | float32 | random | 10000 | 0 | 0 | 0 | 2.86e-28 | 25 |
| default | float32 | corners | 1152 | 0 | 0 | 0 | 2.68e-37 | 0 |
| default | float64 | random | 10000 | 0 | 0 | 0 | 2.87e-28 | 22 |
| default | float64 | corners | 1152 | 0 | 0 | 0 | 2.68e-37 | 0 |
| plane-parallel | float32 | random | 10000 | 0 | 0 | 0 | 1.15e-28 | 10 |
| plane-parallel | float32 | corners | 1152 | 0 | 0 | 0 | 4.59e-37 | 0 |
| plane-parallel | float64 | random | 10000 | 0 | 0 | 0 | 1.15e-28 | 9 |
| plane-parallel | float64 | corners | 1152 | 0 | 0 | 0 | 4.59e-37 | 0 |
| sos-fast | float32 | random | 10000 | 0 | 0 | 0 | 3.76e-05 | 74 |
| sos-fast | float32 | corners | 1152 | 0 | 0 | 0 | 2.68e-37 | 3 |
| sos-fast | float64 | random | 10000 | 0 | 0 | 0 | 3.76e-05 | 75 |
| sos-fast | float64 | corners | 1152 | 0 | 0 | 0 | 2.68e-37 | 4 |
| sos | float64 | random | 10000 | 0 | 0 | 0 | 3.35e-05 | 410 |
| sos | float64 | corners | 1152 | 0 | 0 | 0 | 2.68e-37 | 43 |
| sos | float32 | random | 10000 | 0 | 0 | 0 | 3.35e-05 | 374 |
| sos | float32 | corners | 1152 | 0 | 0 | 0 | 2.68e-37 | 39 |

Before the clamp of ``atmos_jax._sos`` (same draws, float64, the kernel's azimuth sum without the
clamp): 0 / 2 negative values in the random draws (``sos-fast`` / ``sos``; min -3.2e-4, g 0.93,
AOD 0.78, ssa 0.52, sun 79.5 deg) and 76 / 44 at the corners (min -2.8e-3 / -8.9e-4).
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

CONFIGS = {
    "default": dict(),
    "plane-parallel": dict(geometry="plane-parallel"),
    "sos-fast": dict(multiple_scattering="sos-fast"),
    "sos": dict(multiple_scattering="sos"),
}
CORNER_SUNS_DEG = (0.0, 30.0, 60.0, 80.0, 85.0, 88.0, 90.0, 92.0, 95.0)


def box():
    """{name: (lo, hi)} of the fitting box; ``aod550`` stands for c."""
    import fitting

    return dict(fitting.BOUNDS)


def draws(n: int, n_views: int, seed: int = 0, max_sun_deg: float = 85.0) -> dict:
    """``n`` random draws: parameter values, sun zenith (deg) and (n, n_views, 3) view directions."""
    rng = np.random.default_rng(seed)
    b = box()
    out = {k: rng.uniform(lo, hi, n) for k, (lo, hi) in b.items() if k != "aod550"}
    lo, hi = b["aod550"]
    out["aod550"] = np.exp(rng.uniform(np.log(lo), np.log(hi), n))
    out["sun_zenith"] = rng.uniform(0.0, max_sun_deg, n)
    out["views"] = view_dirs(rng.uniform(size=(n, n_views)) ** 3 * 90.0, rng.uniform(0.0, 360.0, (n, n_views)))
    return out


def corners(sun_deg=CORNER_SUNS_DEG, n_views: int = 16) -> dict:
    """Every corner of the box times every sun, with a fixed set of views (near the horizon, toward,
    across and away from the sun, and up to the zenith)."""
    b = box()
    names = list(b)
    grid = np.array(np.meshgrid(*[[0, 1]] * len(names), indexing="ij")).reshape(len(names), -1).T
    rows = [{n: b[n][i] for n, i in zip(names, idx)} for idx in grid]
    out = {n: np.repeat([r[n] for r in rows], len(sun_deg)) for n in names}
    out["sun_zenith"] = np.tile(np.asarray(sun_deg, float), len(rows))
    el = np.resize([0.0, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 60.0, 90.0], n_views)
    az = np.resize([0.0, 40.0, 85.0, 110.0, 180.0, 20.0, 135.0], n_views)
    out["views"] = np.broadcast_to(view_dirs(el, az), (out["sun_zenith"].size, n_views, 3)).copy()
    return out


def view_dirs(elev_deg, rel_az_deg):
    """Unit view vectors (x east, y north, z up) at elevation and azimuth relative to a sun in the south."""
    e, a = np.deg2rad(elev_deg), np.deg2rad(180.0 + np.asarray(rel_az_deg))
    return np.stack([np.cos(e) * np.sin(a), np.cos(e) * np.cos(a), np.sin(e)], -1)


def make_fn(model):
    """jit(vmap(draw -> (radiance (P, C), grad pytree))) for one ``Model``."""
    import atmos_jax as aj

    def one(x, views, sun_zenith):
        dtype = views.dtype
        unit = aj.aerosol_optical_depth(aj.Params(c=1.0, v=x["v"], K=x["K"]).astype(dtype), 550e-9)
        p = aj.Params(c=x["aod550"] * x["aerosol_ssa"] / unit, v=x["v"], K=x["K"], p_n=x["p_n"], g=x["g"],
                      aerosol_ssa=x["aerosol_ssa"], ground_albedo=x["ground_albedo"]).astype(dtype)
        z = jnp.deg2rad(sun_zenith)
        sun = jnp.stack([jnp.zeros_like(z), -jnp.sin(z), jnp.cos(z)])  # sun in the south
        f = lambda q: aj.sky_radiance(views, sun, q, model)  # noqa: E731
        val = f(p)
        grad = jax.grad(lambda q: jnp.sum(f(q)))(p)
        return val, grad

    return jax.jit(jax.vmap(one))


def sweep(fn, data: dict, dtype, batch: int) -> dict:
    """Counts over all draws of ``data`` (padded to whole batches) for ``fn = make_fn(model)``."""
    n = data["sun_zenith"].size
    keys = [k for k in data if k not in ("views", "sun_zenith")]
    neg = nonfin = gnonfin = 0
    worst = np.inf
    worst_draw = None
    for start in range(0, n, batch):
        idx = np.arange(start, start + batch) % n
        valid = np.arange(start, start + batch) < n
        x = {k: jnp.asarray(data[k][idx], dtype) for k in keys}
        val, grad = fn(x, jnp.asarray(data["views"][idx], dtype), jnp.asarray(data["sun_zenith"][idx], dtype))
        val = np.asarray(val, np.float64)[valid]
        leaves = np.stack([np.asarray(leaf, np.float64)[valid] for leaf in jax.tree_util.tree_leaves(grad)], -1)
        neg += int((val < 0).sum())
        nonfin += int((~np.isfinite(val)).sum())
        gnonfin += int((~np.isfinite(leaves)).sum())
        fin = np.where(np.isfinite(val), val, np.inf)
        if fin.size and fin.min() < worst:
            worst = float(fin.min())
            i = int(np.unravel_index(np.argmin(fin), fin.shape)[0])
            worst_draw = {k: float(data[k][idx[valid][i]]) for k in keys + ["sun_zenith"]}
    return dict(draws=n, negative=neg, nonfinite=nonfin, grad_nonfinite=gnonfin, min=worst, worst=worst_draw)


G_VALUES = (-0.95, -0.9, -0.85, -0.8, -0.7, -0.5, 0.0, 0.5, 0.8, 0.9, 0.95, 0.98)
G_SCENES = ((0.2, 40.0), (0.5, 70.0), (1.5, 80.0))  # (AOD(550), sun zenith deg); v 3.3, ssa 0.9, albedo 0.1
G_REFERENCE = "sos:16,32,32,32,91"


def g_accuracy(configs=("sos-fast", "sos"), g_values=G_VALUES, scenes=G_SCENES, reference=G_REFERENCE) -> list:
    """Multiple-scattering error against a converged SOS, per g: where the supported g range comes from.

    The kernel (``atmos_jax.diffuse_radiance_layered``, plane-parallel beam) is fed HG moments
    ``g^l`` directly, so g outside ``Params``' range can be measured. Error: max and RMS over a
    13 x 7 azimuth x elevation grid (0 ... 90 deg) and the RGB bands of ``|MS - MS_ref| / (SS + MS_ref)``.
    """
    import atmos_jax as aj

    el, az = np.meshgrid([0.0, 1.0, 3.0, 10.0, 30.0, 60.0, 90.0], np.linspace(0.0, 180.0, 13))
    views = jnp.asarray(view_dirs(el.ravel(), az.ravel()))
    wl = jnp.asarray(np.asarray(aj.Model().band_wavelengths_nm) * 1e-9)
    single = aj.Model(geometry="plane-parallel")

    def make(spec):
        cfg = aj.sos_config(spec)
        L = 2 * cfg.n_streams

        def one(g, aod, sun_zenith):
            unit = aj.aerosol_optical_depth(aj.Params(c=1.0, v=3.3), 550e-9)
            p = aj.Params(c=aod * 0.9 / unit, v=3.3, g=g, aerosol_ssa=0.9, ground_albedo=0.1)
            z = jnp.deg2rad(sun_zenith)
            sun = jnp.stack([jnp.zeros_like(z), -jnp.sin(z), jnp.cos(z)])
            tr, ta, _ = aj.atmosphere_layers(aj.rayleigh_optical_depth(p, wl), aj.aerosol_optical_depth(p, wl),
                                             p.rayleigh_scale_height, p.aerosol_scale_height, cfg.n_layers)
            chi = jnp.broadcast_to(jnp.cumprod(jnp.full((L + 1,), g).at[0].set(1.0)), (wl.shape[0], L + 1))
            cos_t = jnp.clip(views @ sun, -1.0, 1.0)
            sv, s0 = jnp.sqrt(1.0 - views[:, 2] ** 2), jnp.sin(z)
            cos_raz = jnp.clip((cos_t - views[:, 2] * sun[2]) / jnp.maximum(sv * s0, 1e-12), -1.0, 1.0)
            ms = aj.diffuse_radiance_layered(tr, ta, 0.9, chi, sun[2], views[:, 2], cos_raz, 0.1, cfg,
                                             p.p_n / (2.0 - p.p_n))
            return ms, aj.sky_spectral_radiance(views, sun, p, single)

        return jax.jit(jax.vmap(one, in_axes=(0, None, None)))

    gs = jnp.asarray(g_values)
    ref = make(reference)
    fns = {c: make(c) for c in configs}
    rows = []
    for aod, sz in scenes:
        ms_ref, ss = (np.asarray(a) for a in ref(gs, aod, sz))
        for c, fn in fns.items():
            ms = np.asarray(fn(gs, aod, sz)[0])
            err = np.abs(ms - ms_ref) / (ss + ms_ref)
            for i, g in enumerate(g_values):
                rows.append(dict(config=c, aod=aod, sun_zenith=sz, g=g, max=float(err[i].max()),
                                 rms=float(np.sqrt(np.mean(err[i] ** 2)))))
    return rows


def print_g_accuracy(rows) -> None:
    scenes = sorted({(r["aod"], r["sun_zenith"]) for r in rows})
    print("| config | g | " + " | ".join(f"AOD {a:g}, sun {s:g}: max / RMS" for a, s in scenes) + " |")
    print("|---|---|" + "---|" * len(scenes))
    for c in dict.fromkeys(r["config"] for r in rows):
        for g in dict.fromkeys(r["g"] for r in rows):
            cells = [next(f"{r['max']:.1%} / {r['rms']:.1%}" for r in rows
                          if (r["config"], r["g"], r["aod"], r["sun_zenith"]) == (c, g) + sc) for sc in scenes]
            print(f"| {c} | {g:+.2f} | " + " | ".join(cells) + " |", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=10000, help="random draws per configuration and dtype")
    ap.add_argument("--views", type=int, default=16, help="view directions per draw")
    ap.add_argument("--batch", type=int, default=250, help="draws per jitted call")
    ap.add_argument("--quick", action="store_true", help="500 draws, default and sos-fast only")
    ap.add_argument("--configs", default=",".join(CONFIGS), help="comma-separated subset of " + ",".join(CONFIGS))
    ap.add_argument("--dtypes", default="float32,float64")
    ap.add_argument("--no-corners", action="store_true", help="skip the box corners")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--g-accuracy", action="store_true",
                    help=f"instead: multiple-scattering error per g against {G_REFERENCE} (the supported g range)")
    a = ap.parse_args(argv)
    jax.config.update("jax_enable_x64", True)
    import atmos_jax as aj

    if a.g_accuracy:
        print_g_accuracy(g_accuracy())
        return 0

    configs = ["default", "sos-fast"] if a.quick else [c.strip() for c in a.configs.split(",")]
    n_draws = 500 if a.quick else a.draws
    sets = {"random": draws(n_draws, a.views, a.seed)}
    if not a.no_corners:
        sets["corners"] = corners(n_views=a.views)
    print("| config | dtype | set | draws | negative values | non-finite values | non-finite gradients | min radiance"
          " | s |")
    print("|---|---|---|---|---|---|---|---|---|")
    bad = 0
    for name in configs:
        fn = make_fn(aj.Model(**CONFIGS[name]))  # compiles once per dtype (same batch and view count)
        for dt in a.dtypes.split(","):
            for set_name, data in sets.items():
                t0 = time.perf_counter()
                r = sweep(fn, data, getattr(jnp, dt.strip()), a.batch)
                bad += r["negative"] + r["nonfinite"] + r["grad_nonfinite"]
                print(f"| {name} | {dt} | {set_name} | {r['draws']} | {r['negative']} | {r['nonfinite']} | "
                      f"{r['grad_nonfinite']} | {r['min']:.3g} | {time.perf_counter() - t0:.0f} |", flush=True)
                if r["negative"] or r["nonfinite"]:
                    print(f"    worst draw: {r['worst']}", flush=True)
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
