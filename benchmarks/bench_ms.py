"""With multiple scattering on (the default of photo and spectrum fits): forward, Jacobian, fit and MCMC rows.

The models are the ones the fits themselves choose (``model="auto"``, ``multiple_scattering="auto"``):

* photo: a 128 x 128 (``--quick``: 32 x 32) all-sky fisheye, sun zenith 50 deg, rendered with
  ``Model(nodes=8, multiple_scattering="sos", spectral="linear-srgb", solar="astm-g173")`` (AOD(550)
  0.15, v 3.3, 1 % noise, exposure 25) and fitted with a default ``fitting.fit_image`` (its pixel budget
  of 4096 directions, exposure profiled out). Its chosen model (``result.fit_args.model``) is the model
  of the forward and Jacobian rows.
* spectrum: the 200-sample spectrum of ``bench_mcmc`` (one direction, absolute, no exposure); its
  model is ``fitting.auto_model`` on that direction at 400/600/800 nm, as ``fitting.fit_spectra`` does.

Rows:

* forward: (a) a 512 x 512 RGB frame (``spectral="rgb"``, float32) with the photo fit's geometry,
  nodes and multiple-scattering setting, as a user renders it (``render_directions``: its parts called
  from one thread per core, each solving the multiple-scattering field once), beside the same frame's
  single scattering in the same parts; (b) the fit's own model at its 4096 directions, float64
  (``sky_radiance_scans``, what a fit's whole-model evaluation costs); (c) the field alone there;
  (d, e) ``render_skyview`` and ``render_rows`` of (a)'s model on (a)'s frame, their field solved in the call.
  Max relative error over the ``bench_forward`` direction set (sun zenith 50 and 85 deg) against the
  most complete reference of the repository: the single-scattering reference (spherical, nested
  sun-path quadrature, 256 x 128 nodes, float64) plus ``atmos_jax.MS_REFERENCE`` polarized
  (``POLARIZATION_REFERENCE``), the reference of ``atmos_jax.choose_model``.
* Jacobian (the fit's model, directions, data and free parameters, float64, ``jax.jacfwd``): the
  solver's residual with the multiple-scattered part replaced by its first-order expansion (what
  each solver step differentiates; ``fitting._solve``), and the expansion's update per outer step
  (the field and its Jacobian by one forward pass with n tangents, as ``ms_update_arrays``), each
  against the whole-model forward: the fit's own programs, ``fitting.residuals`` (with and without
  the expansion) and ``fitting.ms_update_arrays``; ``cost_rel_diff`` checks that the residual
  reproduces the fit's cost at its optimum.
* fit: wall time of ``fitting.fit_image`` (model choice, solves, diagnostics), first call (compiles)
  and a second call in the same process; solver steps, outer iterations (solves with the expansion,
  counted through ``atmos_jax.persistent_call``) and the errors of AOD(550), v against the truth.
* MCMC: log-prob evaluations/s (jit+vmap) of ``bench_mcmc``'s spectrum with the spectrum fit's model
  (the whole model, as ``fitting.sample_posterior`` evaluates it), beside single scattering.
"""

from __future__ import annotations

import collections
import pathlib
import tempfile
import time

import jax
import jax.numpy as jnp
import numpy as np

import atmos_jax as aj
import fitting

from . import hemisphere_dirs, timed

SUN_ZENITH, SUN_AZIMUTH = 50.0, 135.0
AOD550, V, EXPOSURE, NOISE, SEED = 0.15, 3.3, 25.0, 0.01, 7
TRUTH_MODEL = aj.Model(nodes=8, multiple_scattering="sos", spectral="linear-srgb", solar="astm-g173")


def _camera(n: int) -> dict:
    return {"model": "fisheye-equidistant", "width": n, "height": n, "cx": n / 2, "cy": n / 2, "radius_px": n / 2}


def write_photo(folder: pathlib.Path, n: int):
    """The synthetic photo (EXR in ``folder``) and its scene: (image path, ``fitting.Scene``)."""
    c = AOD550 / float(fitting.aod_per_unit_c(V, aj.Params().K))
    cam = aj.camera_from_dict(_camera(n))
    sun = aj.sun_direction(SUN_ZENITH, SUN_AZIMUTH)
    with jax.enable_x64(True):
        clean = np.asarray(aj.render(cam, sun, aj.Params(c=c, v=V), TRUTH_MODEL)) * EXPOSURE
    noisy = clean * (1.0 + NOISE * np.random.default_rng(SEED).standard_normal(clean.shape))
    path = folder / "sky.exr"
    aj.write_exr(path, noisy, overwrite=True)
    scene = fitting.load_scene(overrides={"sun": {"zenith_deg": SUN_ZENITH, "azimuth_deg": SUN_AZIMUTH},
                                          "camera": _camera(n), "color": {"space": "linear-srgb"}})
    return path, scene


def _counting_calls():
    """Wrap ``atmos_jax.persistent_call`` (which fitting's solver calls by its public name) to count programs."""
    real = aj.persistent_call
    counts = collections.Counter()

    def counting(fn, *args, **kw):
        counts[getattr(fn, "__name__", "?")] += 1
        return real(fn, *args, **kw)

    return real, counting, counts


def photo_fit(n: int) -> tuple[dict, object]:
    """Two default ``fit_image`` calls on the synthetic photo: (row, the second result)."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        path, scene = write_photo(pathlib.Path(tmp), n)
        real, counting, counts = _counting_calls()
        aj.persistent_call = counting
        try:
            for _ in range(2):
                counts.clear()
                t0 = time.perf_counter()
                res = fitting.fit_image(path, scene)
                wall = time.perf_counter() - t0
                p = res.params()
                aod = float(p.c * fitting.aod_per_unit_c(p.v, p.K))
                rows.append(dict(wall_s=wall, fit_wall_time_s=float(res.wall_time_s), steps=int(res.n_steps),
                                 outer_iterations=counts["solve_arrays"], expansions=counts["ms_update_arrays"],
                                 status=res.status, aod550=aod, v=float(p.v),
                                 refit=bool((res.model_choice or {}).get("first_choice"))))
        finally:
            aj.persistent_call = real
    model = res.fit_args.model
    first, warm = rows
    obs = res.fit_args.obs
    out = dict(grid=f"{n}x{n}", camera="fisheye-equidistant", pixels=int(np.asarray(obs.weight).any(axis=1).sum()),
               rows=int(obs.view_dirs.shape[0]),
               free=list(res.free), truth=dict(aod550=AOD550, v=V), truth_model=TRUTH_MODEL.describe(),
               model=model.describe(), model_words=describe(model), first_call=first, warm=warm,
               rel_error=dict(aod550=abs(warm["aod550"] / AOD550 - 1), v=abs(warm["v"] / V - 1)))
    print(f"  ms fit {n}x{n} ({describe(model)}): warm {warm['wall_s']:.2f} s, first {first['wall_s']:.1f} s, "
          f"{warm['steps']} steps, {warm['outer_iterations']} outer iterations, AOD {warm['aod550']:.4f} "
          f"v {warm['v']:.3f}", flush=True)
    return out, res


def describe(model) -> str:
    """A model in words: geometry, nodes, spectral mode, multiple scattering, polarization."""
    bands = len(model.band_wavelengths_nm)
    return (f"{model.geometry} {model.nodes} nodes, {model.spectral} ({bands} bands), multiple scattering "
            f"{model.multiple_scattering}, polarization {model.polarization}")


# ---------------------------------------------------------------- forward
def _ms_reference(model):
    return aj.reference_model(model.replace(multiple_scattering=aj.MS_REFERENCE,
                                            polarization=aj.POLARIZATION_REFERENCE))


def _split_radiance(dirs, sun, params, model, chunk):
    """Single scattering (chunked ``render_directions``) + one multiple-scattering field for all ``dirs``."""
    single = aj.render_directions(dirs, sun, params, model.replace(multiple_scattering="none"), chunk_pixels=chunk)
    ms = aj.multiple_scattering_scans(dirs, sun[None], jnp.zeros(dirs.shape[0], jnp.int32), params, model)
    return single + ms


_split_jit = jax.jit(_split_radiance, static_argnums=(3, 4))


def forward_rows(fit_model, fit_dirs, quick: bool) -> list[dict]:
    from .bench_forward import error_directions, errors

    p = aj.Params.from_turbidity(3.0)
    rgb = aj.Model(geometry=fit_model.geometry, nodes=fit_model.nodes, multiple_scattering=fit_model.multiple_scattering,
                   polarization=fit_model.polarization)
    n_grid = 16 if quick else 32
    ref_nodes = (128, 64) if quick else (256, 128)
    rows = []
    frame = hemisphere_dirs(128 if quick else 512)
    v = jnp.asarray(frame, jnp.float32)
    s = jnp.asarray(aj.sun_direction(SUN_ZENITH, SUN_AZIMUTH), jnp.float32)
    # the frame as a user renders it: render_directions with the multiple-scattering model (its parts in
    # threads, each solving the field once), beside its single scattering in the same parts
    first, med, _ = timed(lambda: aj.render_directions(v, s, p.astype(jnp.float32), rgb, chunk_pixels=16384), 9)
    first_ss, med_ss, _ = timed(lambda: aj.render_directions(v, s, p.astype(jnp.float32),
                                                             rgb.replace(multiple_scattering="none"),
                                                             chunk_pixels=16384), 9)
    row = dict(label=f"{len(frame)} directions RGB float32: render_directions (one field per part)", model=rgb.describe(),
               model_words=describe(rgb), pixels=len(frame), dtype="float32", frame_ms=med * 1e3,
               compile_s=first - med, single_scattering_ms=med_ss * 1e3)
    with jax.enable_x64(True):
        for sz in (50.0, 85.0):
            d, sun, masks = error_directions(sz, n_grid)
            ref_m = _ms_reference(rgb).replace(nodes=ref_nodes[0], sun_nodes=ref_nodes[1])
            ref = np.asarray(_split_jit(jnp.asarray(d), jnp.asarray(sun), p.astype(jnp.float64), ref_m, 64))
            val = np.asarray(_split_jit(jnp.asarray(d, jnp.float32), jnp.asarray(sun, jnp.float32),
                                        p.astype(jnp.float32), rgb, 4096), np.float64)
            for k, e in errors(val, ref, masks).items():
                row[f"sz{int(sz)}_{k}"] = e
    rows.append(row)
    print(f"  ms forward {row['label']}: {row['frame_ms']:.1f} ms (single scattering {row['single_scattering_ms']:.1f}"
          f" ms); max err {row['sz50_dome_max']:.2e} / {row['sz85_dome_max']:.2e}", flush=True)
    with jax.enable_x64(True):
        dirs = jnp.asarray(fit_dirs)
        sun = jnp.asarray(aj.sun_direction(SUN_ZENITH, SUN_AZIMUTH), jnp.float64)
        idx = jnp.zeros(dirs.shape[0], jnp.int32)
        pp = p.astype(jnp.float64)
        whole = jax.jit(lambda d, pr: aj.sky_radiance_scans(d, sun[None], idx, pr, fit_model))
        field = jax.jit(lambda d, pr: aj.multiple_scattering_scans(d, sun[None], idx, pr, fit_model))
        f1, m1, _ = timed(lambda: whole(dirs, pp), 9)
        f2, m2, _ = timed(lambda: field(dirs, pp), 9)
    rows.append(dict(label=f"fit's model, {dirs.shape[0]} directions float64: sky_radiance_scans",
                     model=fit_model.describe(), model_words=describe(fit_model), pixels=int(dirs.shape[0]),
                     dtype="float64", frame_ms=m1 * 1e3, compile_s=f1 - m1, field_ms=m2 * 1e3,
                     field_compile_s=f2 - m2))
    print(f"  ms forward fit's model {dirs.shape[0]} dirs: {m1*1e3:.1f} ms (the field alone {m2*1e3:.1f} ms)", flush=True)
    return rows + fast_path_rows(rgb, p, frame, n_grid, ref_nodes)  # after (a) and (b): targets.py reads them there


def fast_path_rows(rgb, p, frame, n_grid: int, ref_nodes) -> list[dict]:
    """(d) ``render_skyview`` and (e) ``render_rows`` of the multiple-scattering RGB model on the 512 x 512 frame
    (its SOS field solved in the call, as those functions do), with their errors against the same reference:
    the sky-view table on the ``bench_forward`` direction set, ``render_rows`` on ``bench_floor.row_grid``."""
    from .bench_floor import row_grid
    from .bench_forward import error_directions, errors

    v = jnp.asarray(frame, jnp.float32)
    side = int(round(len(frame) ** 0.5))
    s = jnp.asarray(aj.sun_direction(SUN_ZENITH, SUN_AZIMUTH), jnp.float32)
    p32 = p.astype(jnp.float32)
    ref_m = _ms_reference(rgb).replace(nodes=ref_nodes[0], sun_nodes=ref_nodes[1])
    def table_at(sz):  # the sky-view table on the bench_forward direction set
        d, sun, masks = error_directions(sz, n_grid)
        val = aj.render_skyview(jnp.asarray(d, jnp.float32), jnp.asarray(sun, jnp.float32), p32, rgb)
        return d, sun, masks, val

    def rows_at(sz):  # render_rows on a grid whose rows share a zenith
        grid = row_grid(sz, n_grid)
        sun = aj.sun_direction(sz, SUN_AZIMUTH)
        val = aj.render_rows(jnp.asarray(grid, jnp.float32), jnp.asarray(sun, jnp.float32), p32, rgb).reshape(-1, 3)
        return grid.reshape(-1, 3), sun, {"dome": np.ones(grid.shape[0] * grid.shape[1], bool)}, val

    out = []
    for label, run, at in (("sky-view table 256x64 + its field", lambda: aj.render_skyview(v, s, p32, rgb), table_at),
                           ("render_rows + its field", lambda: aj.render_rows(v.reshape(side, side, 3), s, p32, rgb),
                            rows_at)):
        first, med, _ = timed(run, 9)
        row = dict(label=f"{len(frame)} directions RGB float32: {label}", model=rgb.describe(), model_words=describe(rgb),
                   pixels=len(frame), dtype="float32", frame_ms=med * 1e3, compile_s=first - med)
        for sz in (50.0, 85.0):
            d, sun, masks, val = at(sz)
            with jax.enable_x64(True):
                ref = np.asarray(_split_jit(jnp.asarray(d), jnp.asarray(sun), p.astype(jnp.float64), ref_m, 64))
            for k, e in errors(np.asarray(val, np.float64), ref, masks).items():
                row[f"sz{int(sz)}_{k}"] = e
        out.append(row)
        print(f"  ms forward {row['label']}: {row['frame_ms']:.1f} ms; max err {row['sz50_dome_max']:.2e} / "
              f"{row['sz85_dome_max']:.2e}", flush=True)
    return out


# ---------------------------------------------------------------- Jacobian
def jacobian_rows(res) -> dict:
    # the fit's own residual programs (fitting.residuals, fitting.ms_update_arrays), as its solver runs them
    args = res.fit_args.with_ms_linear(None)  # the whole model: the multiple scattering solved at every call
    lin_args = res.fit_args  # with the expansion about the last outer iteration's estimates
    with jax.enable_x64(True):
        theta = jnp.asarray(res.theta, jnp.float64)
        progs = {
            "whole-model residual (forward)": jax.jit(lambda t: fitting.residuals(t, args)),
            "solver residual with the expansion (forward)": jax.jit(lambda t: fitting.residuals(t, lin_args)),
            "solver residual with the expansion: value + jacfwd": jax.jit(jax.jacfwd(
                lambda t: (fitting.residuals(t, lin_args),) * 2, has_aux=True)),
            "whole model: value + jacfwd": jax.jit(jax.jacfwd(lambda t: (fitting.residuals(t, args),) * 2,
                                                                has_aux=True)),
            "expansion update per outer step (field + n tangents, residuals)": jax.jit(
                lambda t: fitting.ms_update_arrays(t, lin_args)),
        }
        times = {}
        for name, f in progs.items():
            first, med, _ = timed(lambda f=f: f(theta), 7)
            times[name] = dict(ms=med * 1e3, compile_s=first - med)
        r = np.asarray(progs["solver residual with the expansion (forward)"](theta))
        jac = np.asarray(progs["solver residual with the expansion: value + jacfwd"](theta)[0])
    fwd = times["whole-model residual (forward)"]["ms"]
    lin_fwd = times["solver residual with the expansion (forward)"]["ms"]
    out = dict(model=args.model.describe(), model_words=describe(args.model), rows=int(args.obs.view_dirs.shape[0]),
               channels=int(args.obs.observed.shape[1]), free=list(res.free), dtype="float64", times=times,
               ratio_solver_jacobian_to_whole_forward=times["solver residual with the expansion: value + jacfwd"]["ms"] / fwd,
               ratio_solver_jacobian_to_solver_forward=times["solver residual with the expansion: value + jacfwd"]["ms"]
               / lin_fwd,
               ratio_update_to_whole_forward=times["expansion update per outer step (field + n tangents, residuals)"]["ms"]
               / fwd,
               ratio_whole_jacobian_to_whole_forward=times["whole model: value + jacfwd"]["ms"] / fwd,
               cost_rel_diff=abs(0.5 * float(np.sum(r * r)) / res.cost - 1),
               jacobian_finite=bool(np.all(np.isfinite(jac))))
    print(f"  ms jacobian ({out['rows']} rows x {out['channels']}): solver value+jac / whole forward "
          f"x{out['ratio_solver_jacobian_to_whole_forward']:.2f}, / its own forward "
          f"x{out['ratio_solver_jacobian_to_solver_forward']:.2f}; update x{out['ratio_update_to_whole_forward']:.2f}; "
          f"cost check {out['cost_rel_diff']:.1e}", flush=True)
    return out


# ---------------------------------------------------------------- MCMC
def spectrum_model():
    """The model a default ``fit_spectra`` of ``bench_mcmc``'s spectrum gets: (model, the choice's facts)."""
    from .bench_mcmc import WL

    view = np.asarray(aj.direction_from_angles(np.deg2rad(60.0), np.deg2rad(300.0)))
    scene = {"sun_dir": np.asarray(aj.sun_direction(50.0, 135.0)), "view_dirs": view[None], "exposure_free": False}
    bands = (WL[0], WL[len(WL) // 2], WL[-1])
    chosen, facts = fitting.auto_model(aj.Model(), scene, wavelengths_nm=bands, multiple_scattering="auto")
    return chosen.replace(spectral="spectrum", wavelengths_nm=WL, solar="flat"), facts


def expanded_log_prob(model):
    """bench_mcmc's log-prob with the multiple-scattered part expanded to first order about the truth, as
    ``fitting.sample_posterior``'s walkers evaluate a multiple-scattering fit (single scattering exact):
    (log_prob, theta_true)."""
    from .bench_mcmc import log_prob_from, params_of, spectrum_case

    view, sun, data, sigma, theta_true = spectrum_case(model)
    single = model.replace(multiple_scattering="none")
    t0 = jnp.asarray(theta_true)

    def ms(t):
        return aj.sky_radiance(view, sun, params_of(t), model) - aj.sky_radiance(view, sun, params_of(t), single)

    value, jac = jax.jit(lambda t: (ms(t), jax.jacfwd(ms)(t)))(t0)  # (B,), (B, 3)
    return log_prob_from(lambda t: aj.sky_radiance(view, sun, params_of(t), single)
                         + jnp.maximum(value + jac @ (t - t0), 0.0), data, sigma), theta_true


def mcmc_rows(quick: bool) -> dict:
    from .bench_mcmc import log_prob_factory

    model, facts = spectrum_model()
    out = dict(model=model.describe(), model_words=describe(model), choice_note=facts["note"], evals_per_s={})
    # the whole multiple-scattering model costs ~1 s per evaluation on a 2-core CPU (a polarized field
    # of 200 bands): small batches; the expansion (what sample_posterior's walkers evaluate) and single
    # scattering with bench_mcmc's batches
    plans = (("multiple_scattering", model, (2, 4) if quick else (4, 16), 2),
             ("expanded_multiple_scattering", model, (32, 1024), 9),
             ("single_scattering", model.replace(multiple_scattering="none"), (32, 1024), 9))
    with jax.enable_x64(True):
        for label, m, batches, reps in plans:
            log_prob, theta_true = (expanded_log_prob if label.startswith("expanded") else log_prob_factory)(m)
            batched = jax.jit(jax.vmap(log_prob))
            rng = np.random.default_rng(3)
            rates, first = {}, {}
            for batch in batches:
                w = jnp.asarray(theta_true * (1 + 1e-3 * rng.standard_normal((batch, 3))))
                # the median of ``reps`` calls after the compile and warm-up calls (``timed``; one warm-up
                # call for the whole model, whose calls take seconds)
                first[f"vmap_{batch}"], seconds, _ = timed(lambda: batched(w), repeats=reps,
                                                           warmup=3 if reps > 2 else 1)
                rates[f"vmap_{batch}"] = batch / seconds
            out["evals_per_s"][label] = rates
            out.setdefault("first_call_s", {})[label] = first
    ms, ss = out["evals_per_s"]["multiple_scattering"], out["evals_per_s"]["single_scattering"]
    ex = out["evals_per_s"]["expanded_multiple_scattering"]
    print(f"  ms mcmc ({describe(model)}): whole model {max(ms.values()):.3g} evals/s, expanded (the walkers') "
          f"{max(ex.values()):.3g}, single scattering {max(ss.values()):.3g}", flush=True)
    return out


def _section(out: dict, name: str, fn):
    """``out[name] = fn()``; a failure is recorded (``{"error": ...}``) so that run_all keeps the other results."""
    try:
        out[name] = fn()
    except Exception as e:  # noqa: BLE001 - any failure of one section; the others still run
        out[name] = {"error": f"{type(e).__name__}: {e}"[:400]}
        print(f"  ms {name}: FAILED {out[name]['error']}", flush=True)
    return out[name]


def run(quick: bool = False) -> dict:
    ref_nodes = (128, 64) if quick else (256, 128)
    out = dict(reference=dict(nodes=ref_nodes[0], sun_nodes=ref_nodes[1], multiple_scattering=aj.MS_REFERENCE,
                              polarization=aj.POLARIZATION_REFERENCE))
    fitted = {}

    def fit():
        with jax.enable_x64(True):
            row, fitted["res"] = photo_fit(32 if quick else 128)
        return row

    _section(out, "fit", fit)
    res = fitted.get("res")
    if res is None:
        for name in ("forward", "jacobian"):
            out[name] = {"error": "not run: the photo fit (whose model and data it uses) failed"}
    else:
        _section(out, "forward", lambda: forward_rows(res.fit_args.model, np.asarray(res.fit_args.obs.view_dirs), quick))
        _section(out, "jacobian", lambda: jacobian_rows(res))
    _section(out, "mcmc", lambda: mcmc_rows(quick))
    return out
