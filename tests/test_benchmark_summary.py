"""``benchmarks.run_all``'s summary and ``benchmarks.targets``: issue 13's targets, the MS rows, old results files.

No benchmark runs here: the tables are built from a results dict (the committed ``benchmarks.json``,
which may predate the multiple-scattering rows, and a small hand-made ``ms`` entry).
"""

from __future__ import annotations

import json
import os
import pathlib

import pytest

_had_flags = "XLA_FLAGS" in os.environ
from benchmarks import run_all  # noqa: E402  (sets XLA_FLAGS for its own process by default)
from benchmarks import targets as summary_targets  # noqa: E402

if not _had_flags:
    os.environ.pop("XLA_FLAGS", None)

ROOT = pathlib.Path(__file__).resolve().parents[1]
META = {"machine": {"cpu": "test cpu", "cores": 2, "device": "cpu:0", "jax": "0", "python": "3", "xla_flags": "",
                    "load_average_at_start": [0.0, 0.0, 0.0]}, "command": "test", "wall_s": 1.0, "date": "today"}


def _ms_entry(frame_ms=55.8, ratio=0.47, rate=1.2):
    times = {name: {"ms": ms, "compile_s": 1.0} for name, ms in (
        ("whole-model residual (forward)", 65.0), ("solver residual with the expansion (forward)", 8.5),
        ("solver residual with the expansion: value + jacfwd", 65.0 * ratio), ("whole model: value + jacfwd", 250.0),
        ("expansion update per outer step (field + n tangents, residuals)", 230.0))}
    call = {"wall_s": 7.2, "fit_wall_time_s": 2.3, "steps": 3, "outer_iterations": 3, "expansions": 4,
            "status": "converged", "aod550": 0.1501, "v": 3.298}
    return {
        "reference": {"nodes": 256, "sun_nodes": 128, "multiple_scattering": "sos:12,24,24,24,61",
                      "polarization": "rayleigh"},
        "forward": [{"label": "262144 directions RGB float32", "model_words": "spherical 6 nodes", "pixels": 262144,
                     "frame_ms": frame_ms, "compile_s": 18.0, "single_scattering_ms": 21.7, "sz50_dome_max": 0.0156,
                     "sz50_dome_rms": 0.0047, "sz85_dome_max": 0.066, "sz85_dome_rms": 0.014},
                    {"label": "fit's model, 4096 directions", "model_words": "spherical 6 nodes, linear-srgb",
                     "pixels": 4096, "frame_ms": 70.0, "compile_s": 19.0, "field_ms": 60.0}],
        "jacobian": {"rows": 4096, "channels": 3, "free": ["c", "v", "g"], "times": times,
                     "ratio_solver_jacobian_to_whole_forward": ratio, "ratio_solver_jacobian_to_solver_forward": 3.6,
                     "ratio_update_to_whole_forward": 3.5, "ratio_whole_jacobian_to_whole_forward": 3.8,
                     "cost_rel_diff": 2e-16},
        "fit": {"grid": "128x128", "pixels": 4096, "model_words": "spherical 6 nodes", "truth": {"aod550": 0.15, "v": 3.3},
                "truth_model": {"nodes": 8, "multiple_scattering": "sos"}, "first_call": dict(call, wall_s=160.0),
                "warm": call, "rel_error": {"aod550": 8e-4, "v": 5e-4}},
        "mcmc": {"model_words": "plane-parallel 3 nodes, spectrum", "evals_per_s": {
            "multiple_scattering": {"vmap_4": rate}, "single_scattering": {"vmap_1024": 2.3e4}}},
    }


def _targets(res):
    return {row[0]: row for row in summary_targets.targets(res)}


def test_issue_13_thresholds():
    res = {"gradients": {"rows": [{"geometry": "spherical", "nodes": 8, "differentiate_nodes": False, "ratio": 3.5}]},
           "mcmc": {"evals_per_s": {"vmap_1024": 2e5, "python_loop": 1e3}},
           "gpu": {"device": "gpu", "fps_1080p_spherical": 150.0}}
    rows = _targets(res)
    assert rows["value + Jacobian (5 params) <= 3x forward"][2] == "FAIL"  # 3.5x: passed issue 4's 5x
    assert rows[">= 3e+05 log-prob evals/s (200-sample spectrum)"][2] == "FAIL"  # 2e5: passed issue 4's 1e5
    assert rows["GPU 1920x1080 >= 200 fps"][2] == "FAIL"  # 150 fps: passed issue 4's 60


def test_multiple_scattering_rows_judged_by_the_single_scattering_targets():
    def statuses(**kw):
        return [r[2] for r in summary_targets.targets({"ms": _ms_entry(**kw)}) if r[0].startswith("multiple scattering")]

    # forward, the fit's model at its budget, Jacobian, fit, MCMC
    assert statuses() == ["FAIL", "reported", "pass", "reported", "FAIL"]  # 55.8 ms; x0.47; 1.2 /s
    # 4 ms but 6.6 % max error still fails; x3.5 > 3; 4e5 /s >= 3e5
    assert statuses(frame_ms=4.0, ratio=3.5, rate=4e5) == ["FAIL", "reported", "FAIL", "reported", "pass"]


@pytest.mark.parametrize("with_ms", [False, True])
def test_summary_from_results_without_or_with_the_new_rows(with_ms):
    path = ROOT / "benchmarks" / "results" / "benchmarks.json"
    res = json.loads(path.read_text())["results"] if path.exists() else {}
    res.pop("ms", None)
    if with_ms:
        res["ms"] = _ms_entry()
    md = run_all.markdown(res, META)
    assert ("## With multiple scattering" in md) == with_ms
    assert ("multiple scattering: default fit_image of a 128x128 photo" in md) == with_ms


def test_a_failed_section_is_recorded_and_summarised(monkeypatch):
    from benchmarks import bench_ms

    def broken(n):
        raise RuntimeError("no photo")

    monkeypatch.setattr(bench_ms, "photo_fit", broken)
    monkeypatch.setattr(bench_ms, "mcmc_rows", lambda quick: _ms_entry()["mcmc"])
    ms = bench_ms.run(quick=True)
    assert ms["fit"] == {"error": "RuntimeError: no photo"}
    assert "not run" in ms["forward"]["error"] and "not run" in ms["jacobian"]["error"]
    rows = [r for r in summary_targets.targets({"ms": ms}) if r[0].startswith("multiple scattering")]
    assert [r[2] for r in rows] == ["error", "error", "error", "FAIL"]  # fit, forward, jacobian; MCMC measured
    assert "Incomplete" in run_all.markdown({"ms": ms}, META)
