"""issue 13's speed targets and the multiple-scattering rows of ``summary.md``: (target, measured, status, note)
rows from the results dict ``benchmarks.run_all`` collects (``targets(results)``)."""

from __future__ import annotations

def _row(rows, **want):
    for r in rows:
        if all(r.get(k) == v for k, v in want.items()):
            return r
    return None


#: issue 13's targets (issue 4's were value + Jacobian <= 5x, fit >= 20x scipy, >= 1e5 log-prob/s, GPU 60 fps)
JACOBIAN_MAX_RATIO = 3.0
FIT_MIN_SPEEDUP = 50.0
LOGPROB_MIN_RATE = 3e5
GPU_MIN_FPS = 200.0
FRAME_MAX_MS = 5.0
TABLE_MAX_MS = 1.0


def _status(ok: bool) -> str:
    return "pass" if ok else "FAIL"


def targets(res: dict) -> list[tuple[str, str, str, str]]:
    """(target, measured, status, note) rows: issue 13's targets, then the multiple-scattering rows."""
    out = []
    fw = res.get("forward")
    if fw:
        rows = fw["rows"]
        ok = [r for r in rows if r["spectral"] == "rgb" and r["dtype"] == "float32" and "table" not in r["label"]
              and "rows" not in r["label"] and max(r["sz50_dome_max"], r["sz85_dome_max"]) <= 0.01]
        best = min(ok, key=lambda r: r["frame_ms"]) if ok else None
        if best:
            out.append((f"512x512 RGB, <= 1 % max rel error, <= {FRAME_MAX_MS:g} ms (CPU, after compile)",
                        f"{best['frame_ms']:.1f} ms ({best['geometry']}, {best['nodes']} nodes; max err "
                        f"{max(best['sz50_dome_max'], best['sz85_dome_max']):.2%})",
                        _status(best["frame_ms"] <= FRAME_MAX_MS), "sun zenith 50 and 85 deg, whole dome"))
        # the target is any camera's (fisheye, pinhole, panorama): the sky-view table; render_rows serves only
        # grids whose rows share a view zenith (panoramas) and is reported beside it
        tabs = [r for r in rows if "table" in r["label"]]
        tab_ok = [r for r in tabs if max(r["sz50_dome_max"], r["sz85_dome_max"]) <= 0.01]
        tb = min(tab_ok or tabs, key=lambda r: r["frame_ms"]) if tabs else None
        by_rows = next((r for r in rows if "rows" in r["label"]), None)
        if tb:
            err = max(tb["sz50_dome_max"], tb["sz85_dome_max"])
            note = "any camera; table rebuilt every frame" + (
                f" (its build {tb['build_ms']:.1f} ms, the rest the per-pixel lookup)" if "build_ms" in tb else "")
            if by_rows:
                note += (f"; grids whose rows share a view zenith (panoramas): render_rows {by_rows['frame_ms']:.1f} ms, "
                         f"max err {max(by_rows['sz50_dome_max'], by_rows['sz85_dome_max']):.2%}")
            out.append((f"<= {TABLE_MAX_MS:g} ms with a sky-view table (build + lookup, error counted)",
                        f"{tb['frame_ms']:.1f} ms ({tb['label']}; max err {err:.2%})",
                        _status(tb["frame_ms"] <= TABLE_MAX_MS and err <= 0.01), note))
        comp = max(r["compile_s"] for r in rows if r["nodes"] <= 16)
        setup = max((r.get("colour_setup_s", 0.0) for r in rows), default=0.0)
        out.append(("compile <= 5 s", f"{comp:.1f} s (worst config with <= 16 nodes)",
                    "pass" if comp <= 5 else "FAIL",
                    f"trace + XLA compile of the first call; the colour tables cost {setup:.1f} s more once per "
                    "process (colour-science's import and integrals), timed apart" if setup > 0 else ""))
    gr = res.get("gradients")
    if gr:
        frozen = [r for r in gr["rows"] if not r.get("differentiate_nodes", True)]
        exact = [r for r in gr["rows"] if r.get("differentiate_nodes", True) and r["geometry"] == "spherical"]
        used = max(r["ratio"] for r in (frozen or gr["rows"]))
        note = "jax.jacfwd, view nodes frozen (as fits use)" if frozen else "jax.jacfwd"
        if frozen and exact:
            note += f"; exact node tangents x{exact[0]['ratio']:.2f}"
        out.append((f"value + Jacobian (5 params) <= {JACOBIAN_MAX_RATIO:g}x forward",
                    f"x{used:.2f} (64x64x3, float64, spherical)", _status(used <= JACOBIAN_MAX_RATIO), note))
    ft = res.get("fitting")
    if ft:
        eq = max(ft["jax"]["rel_error"]) <= max(ft["scipy"]["rel_error"]) * 1.05 + 1e-6
        out.append((f"fit 128x128 >= {FIT_MIN_SPEEDUP:g}x faster than scipy FD at equal or better error",
                    f"x{ft['speedup']:.1f} (x{ft['speedup_with_compile']:.1f} incl. compile); param err "
                    f"{max(ft['jax']['rel_error']):.1e} vs {max(ft['scipy']['rel_error']):.1e}",
                    _status(ft["speedup"] >= FIT_MIN_SPEEDUP and eq), f"{ft['pixels']} pixels" + (
                        f"; the solve's floor, {ft['jax']['steps']} steps x one value + Jacobian pass "
                        f"({ft['floor']['value_and_jacobian_ms']:.1f} ms; forward {ft['floor']['forward_ms']:.1f} "
                        f"ms): x{ft['floor']['speedup_at_floor']:.1f}" if "floor" in ft else "")))
    mc = res.get("mcmc")
    if mc:
        r = max(mc["evals_per_s"].values())
        out.append((f">= {LOGPROB_MIN_RATE:.0e} log-prob evals/s (200-sample spectrum)", f"{r:.3g} /s (jit+vmap)",
                    _status(r >= LOGPROB_MIN_RATE), f"python loop {mc['evals_per_s']['python_loop']:.3g} /s"))
    sc = res.get("scaling")
    if sc:
        s = sc.get("log_log_slope_time_vs_pixels")
        out.append(("cost linear in pixels", f"log-log slope {s:.2f}" if s is not None else "n/a",
                    "pass" if s is not None and 0.8 <= s <= 1.2 else "FAIL", ">= 256^2"))
        pano = _row(sc["pixels"], width=4096, height=2048)
        if pano and "peak_rss_delta_mb" in pano:
            out.append(("4096x2048 panorama within 2 GB", f"{pano['peak_rss_mb']:.0f} MB peak RSS of the render's "
                        f"subprocess ({pano['time_ms'] / 1e3:.1f} s)", "pass" if pano["peak_rss_mb"] <= 2048 else "FAIL",
                        _peak_note(sc["pixels"])))
        else:
            out.append(("4096x2048 panorama within 2 GB", "not run (--quick)", "n/a", ""))
    gp = res.get("gpu")
    if gp:
        if gp.get("skipped"):
            out.append((f"GPU 1920x1080 >= {GPU_MIN_FPS:g} fps", "skipped", "skipped", gp["reason"]))
        else:
            fps = gp["fps_1080p_spherical"]
            out.append((f"GPU 1920x1080 >= {GPU_MIN_FPS:g} fps", f"{fps:.0f} fps", _status(fps >= GPU_MIN_FPS),
                        gp["device"]))
    out += ms_targets(res)
    return out


def ms_reference_words(ms: dict) -> str:
    ref = ms.get("reference")
    if not ref:
        return "against the converged reference"
    return (f"against spherical nested-quadrature {ref['nodes']}x{ref['sun_nodes']}-node float64 single scattering + "
            f"{ref['multiple_scattering']} ({ref['polarization']} polarization)")


def ms_targets(res: dict) -> list[tuple[str, str, str, str]]:
    """The rows with multiple scattering on (``bench_ms``), judged by the single-scattering targets for comparison."""
    ms = res.get("ms")
    if not ms:
        return []
    out = [(f"multiple scattering: {name}", ms[name]["error"], "error", "this section of bench_ms failed")
           for name in ("fit", "forward", "jacobian", "mcmc") if ms_failed(ms, name)]
    cmp = " (the single-scattering target, for comparison)"
    if not ms_failed(ms, "forward", missing=True):
        out += _ms_forward_targets(ms, cmp)
    if not ms_failed(ms, "jacobian", missing=True):
        out.append(_ms_jacobian_target(ms["jacobian"], cmp))
    if not ms_failed(ms, "fit", missing=True):
        out.append(_ms_fit_target(ms["fit"], res.get("fitting")))
    if not ms_failed(ms, "mcmc", missing=True):
        mc = ms["mcmc"]
        r_whole = max(mc["evals_per_s"]["multiple_scattering"].values())
        r_ss = max(mc["evals_per_s"]["single_scattering"].values())
        expanded = mc["evals_per_s"].get("expanded_multiple_scattering")
        r = max(expanded.values()) if expanded else r_whole
        what = ("the multiple-scattered part expanded about the estimates, as sample_posterior's walkers" if expanded
                else "the whole model, as sample_posterior")
        out.append((f"multiple scattering: >= {LOGPROB_MIN_RATE:.0e} log-prob evals/s (200-sample spectrum)" + cmp,
                    f"{r:.3g} /s (jit+vmap; the whole model {r_whole:.3g} /s, without multiple scattering "
                    f"{r_ss:.3g} /s)", _status(r >= LOGPROB_MIN_RATE), mc["model_words"] + f" ({what})"))
    return out


def ms_failed(ms: dict, name: str, missing: bool = False) -> bool:
    """Whether ``bench_ms``'s section ``name`` recorded an error (or, with ``missing``, is absent)."""
    part = ms.get(name)
    return (part is None and missing) or (isinstance(part, dict) and "error" in part)


def _ms_forward_targets(ms: dict, cmp: str) -> list:
    out = []
    fw = ms["forward"][0]
    err = max(fw["sz50_dome_max"], fw["sz85_dome_max"])
    side = int(round(fw["pixels"] ** 0.5))
    out.append((f"multiple scattering: {side}x{side} RGB, <= 1 % max rel error, <= {FRAME_MAX_MS:g} ms" + cmp,
                f"{fw['frame_ms']:.1f} ms (single scattering alone {fw['single_scattering_ms']:.1f} ms); max err "
                f"{fw['sz50_dome_max']:.2%} / {fw['sz85_dome_max']:.2%} (sun zenith 50 / 85 deg)",
                _status(fw["frame_ms"] <= FRAME_MAX_MS and err <= 0.01),
                f"{fw['model_words']}; " + ms_reference_words(ms)))
    if len(ms["forward"]) > 1:
        fb = ms["forward"][1]
        out.append(("multiple scattering: the fit's model at its pixel budget (reported)",
                    f"{fb['frame_ms']:.1f} ms ({fb['pixels']} directions, float64; the field alone "
                    f"{fb['field_ms']:.1f} ms)", "reported", fb["model_words"]))
    fast = [r for r in ms["forward"][2:] if "sz85_dome_max" in r]
    if fast:
        tb = min(fast, key=lambda r: r["frame_ms"])
        err = max(tb["sz50_dome_max"], tb["sz85_dome_max"])
        out.append((f"multiple scattering: <= {TABLE_MAX_MS:g} ms with a sky-view table or per-row fit (build + lookup, "
                    "error counted)" + cmp,
                    f"{tb['frame_ms']:.1f} ms ({tb['label'].split(': ', 1)[-1]}); max err {tb['sz50_dome_max']:.2%} / "
                    f"{tb['sz85_dome_max']:.2%}", _status(tb["frame_ms"] <= TABLE_MAX_MS and err <= 0.01),
                    "; ".join(f"{r['label'].split(': ', 1)[-1]} {r['frame_ms']:.1f} ms" for r in fast)
                    + "; the field solved every frame"))
    return out


def _ms_jacobian_target(jc: dict, cmp: str) -> tuple:
    t = jc["times"]
    solver = t["solver residual with the expansion: value + jacfwd"]["ms"]
    return (f"multiple scattering: value + Jacobian of the solver's residual <= {JACOBIAN_MAX_RATIO:g}x forward" + cmp,
            f"x{jc['ratio_solver_jacobian_to_whole_forward']:.2f} of the whole-model forward, "
            f"x{jc['ratio_solver_jacobian_to_solver_forward']:.2f} of its own ({solver:.1f} ms; {jc['rows']}x"
            f"{jc['channels']}, {len(jc['free'])} params, float64)",
            _status(jc["ratio_solver_jacobian_to_whole_forward"] <= JACOBIAN_MAX_RATIO),
            f"the expansion update per outer step x{jc['ratio_update_to_whole_forward']:.2f}; the whole model's "
            f"value + jacfwd x{jc['ratio_whole_jacobian_to_whole_forward']:.2f}")


def _ms_fit_target(fit: dict, ft) -> tuple:
    w, f = fit["warm"], fit["first_call"]
    note = ""
    if ft:
        note = (f"; single scattering (bench_fitting, {ft['pixels']} pixels): jax {ft['jax']['time_s']:.2f} s, "
                f"scipy FD {ft['scipy']['time_s']:.2f} s")
    return (f"multiple scattering: default fit_image of a {fit['grid']} photo (reported)",
            f"{w['wall_s']:.2f} s after compile ({f['wall_s']:.1f} s with compile); {w['steps']} steps, "
            f"{w['outer_iterations']} outer iterations; AOD(550) err {fit['rel_error']['aod550']:.1e}, "
            f"v err {fit['rel_error']['v']:.1e}", "reported",
            f"{fit['model_words']}; {fit['pixels']} pixels; model choice, solves and diagnostics counted" + note)


def _peak_note(rows) -> str:
    small = _row(rows, width=64, height=64)
    if not small or "peak_rss_mb" not in small:
        return "the render is chunked"
    return (f"the subprocess's own high-water mark; {small['peak_rss_mb']:.0f} MB at 64^2 (imports and compilation); "
            "the render is chunked")
