"""Batch fits (fitting.fit_many, atmos-fit batch): vectorized = single fits, one trace per shape, fault
isolation, resume, the table, a 2-worker Dask LocalCluster and the 2-device sharded batch (both = the
in-process run). Tiny 32x32 fisheye skies, single scattering, one compile per shape."""

import json
import os
import pathlib
import subprocess
import sys

import equinox as eqx
import numpy as np
import pytest

import fitting
from atmos_jax import write_exr
from fitting._batch_solve import batch_solve_function
from fitting.cli import main

from ._synthetic import CAMERAS, SUN, noisy_sky

pytest.importorskip("pandas")
pytest.importorskip("pyarrow")

#: a cheap model (fewer view nodes and colour bands: shorter compiles); any fixed model tests the same paths
MODEL = '{"nodes": 2, "n_bands": 3, "geometry": "plane-parallel"}'
OPTIONS = {"model": MODEL, "multiple_scattering": "none", "max_pixels": 384, "free": "c,v"}
SEEDS = (41, 42, 43)
TIMES = ("2024-05-01T10:00:00Z", "2024-05-01T10:00:30Z", "2024-05-01T10:01:00Z")


def _write_case(d):
    d.mkdir(parents=True, exist_ok=True)
    (d / "scene.json").write_text(json.dumps({"sun": SUN, "camera": CAMERAS["fisheye"]}))
    rows = ["id,kind,data,scene,time"]
    for k, (seed, t) in enumerate(zip(SEEDS, TIMES)):
        write_exr(d / f"sky{k}.exr", noisy_sky("fisheye", seed).pixels, overwrite=True)
        rows.append(f"f{k},image,sky{k}.exr,scene.json,{t}")
    rows += ["missing,image,nope.exr,scene.json,", "f1,image,sky1.exr,scene.json,",
             "empty,image,dark.exr,scene.json,"]
    write_exr(d / "dark.exr", np.zeros((32, 32, 3)), overwrite=True)
    (d / "frames.csv").write_text("\n".join(rows) + "\n")
    return d / "frames.csv"


@pytest.fixture(scope="module")
def batch(tmp_path_factory):
    d = tmp_path_factory.mktemp("batch")
    manifest = _write_case(d / "case")
    before = eqx.debug.get_num_traces(batch_solve_function)
    table, results = fitting.fit_many(manifest, d / "out", options=OPTIONS, batch_size=2)
    traces = eqx.debug.get_num_traces(batch_solve_function) - before
    return d, manifest, table, results, traces


def test_vectorized_batch_equals_single_fits(batch):
    d, _, table, results, _ = batch
    assert set(results) == {"f0", "f1", "f2"}
    for k in (0, 2):  # f2 sits in the padded chunk
        single = fitting.fit_image(str(d / "case" / f"sky{k}.exr"), str(d / "case" / "scene.json"),
                                   model=MODEL, multiple_scattering="none", max_pixels=384, free="c,v")
        many = results[f"f{k}"]
        assert many.status == single.status and many.status.startswith("converged")
        for name in ("c", "v"):
            a, b, s = many.diagnostics.values[name], single.diagnostics.values[name], single.diagnostics.std[name]
            assert abs(a - b) <= max(1e-6 * abs(b), 0.01 * s), (name, a, b, s)
            assert many.diagnostics.std[name] == pytest.approx(s, rel=1e-4)
        assert many.diagnostics.reduced_chi2 == pytest.approx(single.diagnostics.reduced_chi2, rel=1e-6)
        assert many.notes[:len(single.notes) - 1] == single.notes[:len(single.notes) - 1]
        row = table[table["id"] == f"f{k}"].iloc[0]
        assert row["aod_550"] == pytest.approx(single.diagnostics.derived["aod_550"][0], rel=1e-6)
        assert row["v_std"] == pytest.approx(single.diagnostics.std["v"], rel=1e-4)


def test_one_trace_per_shape(batch):
    *_, traces = batch
    # three items in two chunks of two (the last padded): one shape, one trace of the vectorized solve
    assert traces == 1


def test_bad_items_get_one_line_and_the_others_fit(batch):
    _, _, table, _, _ = batch
    assert list(table["id"]) == ["f0", "f1", "f2", "missing", "f1#line6", "empty"]
    status = dict(zip(table["id"], table["status"]))
    errors = dict(zip(table["id"], table["error"]))
    assert all(status[f"f{k}"].startswith("converged") for k in range(3))
    assert "nope.exr" in errors["missing"] and "given twice" in errors["f1#line6"]
    assert status["empty"] == "error" and "fix:" in errors["empty"]
    assert all("\n" not in errors[i] for i in ("missing", "f1#line6", "empty"))


def test_outputs_table_and_time_series(batch):
    import pandas as pd

    d, *_ = batch
    out = d / "out"
    for k in range(3):
        res = json.loads((out / f"f{k}" / "result.json").read_text())
        assert res["status"].startswith("converged") and res["observation"]["max_pixels"] == 384
    parquet = pd.read_parquet(out / "results.parquet")
    csv = pd.read_csv(out / "results.csv")
    assert list(parquet["id"]) == list(csv["id"])
    for col in ("status", "n_warnings", "c", "c_std", "v", "v_std", "aod_550", "aod_550_std", "reduced_chi2",
                "model_geometry", "model_nodes", "multiple_scattering", "wall_time_s", "time"):
        assert col in parquet.columns
    assert (out / "timeseries.png").stat().st_size > 1000
    assert json.loads((out / "batch.json").read_text())["n_errors"] == 3


def test_resume_skips_finished_items_and_refits_changed_ones(batch):
    d, manifest, table, _, _ = batch
    out = d / "out"
    before = eqx.debug.get_num_traces(batch_solve_function)
    again, results = fitting.fit_many(manifest, out, options=OPTIONS, batch_size=2)
    assert results == {}
    cols = ["id", "status", "aod_550"]
    assert again[cols].fillna(0).equals(table[cols].fillna(0))
    for k, seed in ((0, 51), (2, 52)):  # new content under the same names: those two are fitted again
        write_exr(d / "case" / f"sky{k}.exr", noisy_sky("fisheye", seed).pixels, overwrite=True)
    changed, results = fitting.fit_many(manifest, out, options=OPTIONS, batch_size=2)
    assert set(results) == {"f0", "f2"}
    assert eqx.debug.get_num_traces(batch_solve_function) == before  # the same shape: no new trace
    new = dict(zip(changed["id"], changed["aod_550"]))
    old = dict(zip(table["id"], table["aod_550"]))
    assert new["f1"] == old["f1"] and new["f0"] != old["f0"]


def test_cli_batch(batch, tmp_path, capsys):
    d, manifest, *_ = batch
    assert main(["batch", str(manifest), "--out", str(tmp_path / "cli"), "--workers", "0", "--model", MODEL,
                 "--multiple-scattering", "none", "--max-pixels", "384", "--free", "c,v", "--batch-size", "2",
                 "--no-progress"]) == 0
    said = capsys.readouterr()
    assert "3 of 6 items fitted" in said.out and "nope.exr" in said.err
    bad = tmp_path / "bad.csv"
    bad.write_text("id,kind,data\n")
    assert main(["batch", str(bad), "--out", str(tmp_path / "o"), "--workers", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "no column scene" in err and "fix:" in err
    assert not (tmp_path / "o").exists()


def _estimates(results):
    return {i: (r.diagnostics.values["c"], r.diagnostics.values["v"], r.diagnostics.std["v"])
            for i, r in results.items()}


def test_two_worker_local_cluster_equals_in_process(batch, tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed")
    d, manifest, _, results, _ = batch
    case = tmp_path / "case"
    _write_case(case)  # the original content (the resume test rewrote two frames of the fixture's case)
    monkeypatch.setenv("ATMOS_JAX_CACHE", "none")  # the workers share this process: leave its config alone
    # two workers in this process (its compiled solver is reused: no compile here); `atmos-fit batch
    # --workers N` starts them as processes, whose task pickling is checked below
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None,
                                  silence_logs=40) as cluster:
        table, remote = fitting.fit_many(case / "frames.csv", tmp_path / "out", options=OPTIONS, batch_size=2,
                                         scheduler=cluster.scheduler_address)
    assert set(remote) == {"f0", "f1", "f2"} and set(table["batch_group"].dropna()) == {0}
    want = _estimates(results)
    for i, (c, v, sv) in _estimates(remote).items():
        assert c == pytest.approx(want[i][0], rel=1e-9) and v == pytest.approx(want[i][1], rel=1e-9)
        assert sv == pytest.approx(want[i][2], rel=1e-6)
    assert dict(zip(table["id"], table["status"]))["missing"] == "error"


def test_tasks_survive_pickling(batch, tmp_path):
    """What a process worker receives: a pickled task, fitted there the same (here: compiled already)."""
    import cloudpickle

    from fitting._batch import _plan, run_task
    from fitting._manifest import manifest_items

    case = tmp_path / "case"
    _write_case(case)
    todo = [(i, OPTIONS) for i in manifest_items(case / "frames.csv") if i.error is None and i.id.startswith("f")]
    tasks, errors = _plan(todo, 2, 15.0, None)
    assert [t.ids for t in tasks] == [["f0", "f1"], ["f2"]] and [t.size for t in tasks] == [2, 2] and not errors
    want = _estimates(batch[3])
    for task in tasks:
        for item_id, _, res, err in run_task(cloudpickle.loads(cloudpickle.dumps(task))):
            assert err is None and res.diagnostics.values["v"] == pytest.approx(want[item_id][1], rel=1e-9)


def chunk_solutions(manifest, options, shard):
    """[theta..., n_steps, cost] of the first chunk's first solve (``shard``: over the devices or not)."""
    from fitting._batch import _plan
    from fitting._batch_prepare import fixed_and_start
    from fitting._batch_solve import pad_observation, solve_batch, stack_args
    from fitting._least_squares import make_args
    from fitting._manifest import manifest_items

    todo = [(i, options) for i in manifest_items(manifest) if i.error is None and i.id.startswith("f")]
    task = _plan(todo, 2, 15.0, None)[0][0]
    setups = [fixed_and_start(p.free, p.fixed) for p in task.prepared]
    args = [make_args(pad_observation(p.obs, task.rows), fp, task.model, fixed)
            for p, (fp, fixed, _) in zip(task.prepared, setups)]
    theta0 = np.stack([np.asarray(fp.theta_from_values(start)) for fp, _, start in setups])
    sols = solve_batch(stack_args(args), theta0, shard=shard)
    return [[float(x) for x in s.theta] + [s.n_steps, s.cost] for s in sols]


SHARDED = """
import json, sys
import jax
jax.config.update("jax_enable_x64", True)
sys.path.insert(0, sys.argv[1])
from tests.fitting.test_batch import chunk_solutions
assert jax.device_count() == 2
print(json.dumps(chunk_solutions(sys.argv[2], json.loads(sys.argv[3]), shard=True)))
"""


@pytest.mark.slow
def test_two_device_sharded_batch_equals_unsharded(batch, tmp_path):
    """The batch axis split over two (forced CPU) devices gives the unsharded solve's values, steps and costs."""
    case = tmp_path / "case"
    _write_case(case)
    env = dict(os.environ, JAX_PLATFORMS="cpu", XLA_FLAGS="--xla_force_host_platform_device_count=2")
    root = str(pathlib.Path(__file__).resolve().parents[2])
    run = subprocess.run([sys.executable, "-c", SHARDED, root, str(case / "frames.csv"), json.dumps(OPTIONS)],
                         capture_output=True, text=True, env=env, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    sharded = np.array(json.loads(run.stdout.strip().splitlines()[-1]))
    plain = np.array(chunk_solutions(case / "frames.csv", OPTIONS, shard=False))  # compiled by the fixture
    assert sharded.shape == plain.shape == (2, 4)
    np.testing.assert_allclose(sharded, plain, rtol=1e-9, atol=0)


def test_batch_with_multiple_scattering_equals_single_fits(tmp_path):
    # the batch solver iterates the multiple-scattering expansion per item, as the single fit does
    ms = "sos:2,4,2,4"
    (tmp_path / "scene.json").write_text(json.dumps({"sun": SUN, "camera": CAMERAS["fisheye"]}))
    rows = ["id,kind,data,scene"]
    for k, seed in enumerate(SEEDS[:2]):
        write_exr(tmp_path / f"sky{k}.exr", noisy_sky("fisheye", seed).pixels, overwrite=True)
        rows.append(f"m{k},image,sky{k}.exr,scene.json")
    (tmp_path / "ms.csv").write_text("\n".join(rows) + "\n")
    options = dict(OPTIONS, multiple_scattering=ms)
    _, results = fitting.fit_many(tmp_path / "ms.csv", tmp_path / "out", options=options, batch_size=2)
    for k in range(2):
        single = fitting.fit_image(str(tmp_path / f"sky{k}.exr"), str(tmp_path / "scene.json"), model=MODEL,
                                   multiple_scattering=ms, max_pixels=384, free="c,v")
        many = results[f"m{k}"]
        assert many.model["multiple_scattering"] == ms and many.status.startswith("converged")
        assert many.fit_args.ms_linear is not None
        for name in ("c", "v"):
            a, b, s = many.diagnostics.values[name], single.diagnostics.values[name], single.diagnostics.std[name]
            assert abs(a - b) <= max(1e-6 * abs(b), 0.02 * s), (name, a, b, s)
            assert many.diagnostics.std[name] == pytest.approx(s, rel=1e-3)


def test_resume_key_covers_the_files_a_scene_names(tmp_path):
    """A changed QE curve (or frame, flat field) named in the scene refits the item; an unrelated file does not."""
    from fitting._batch import input_key
    from fitting._manifest import ManifestItem

    (tmp_path / "qe.csv").write_text("wavelength_nm,red,green,blue\n400,0.1,0.2,0.9\n700,0.9,0.2,0.1\n")
    (tmp_path / "sky.exr").write_bytes(b"pixels")
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps({"sun": SUN, "color": {"space": "camera", "response": "qe.csv"}}))
    item = ManifestItem(id="a", kind="image", data=tmp_path / "sky.exr", scene=scene)
    key = input_key(item, {})
    (tmp_path / "other.csv").write_text("x")
    assert input_key(item, {}) == key
    (tmp_path / "qe.csv").write_text("wavelength_nm,red,green,blue\n400,0.1,0.2,0.8\n700,0.9,0.2,0.1\n")
    assert input_key(item, {}) != key
