"""Many skies in one run: :func:`fit_many` (manifest -> grouped, vectorized fits -> results + one table).

Flow: items (a manifest, case folders, or a list) -> each item's inputs read and checked
(a bad item gets its one-line error and the others go on) -> photos grouped by shape and
settings (:func:`fitting._batch_prepare.group_key`) -> ONE model choice per group -> each
group cut into equal chunks fitted by one vectorized Levenberg-Marquardt
(:func:`fitting._batch_solve.solve_batch`, one compile per shape) -> ``DIR/<id>/result.json``
per item, written as each chunk finishes -> ``DIR/results.parquet`` and ``results.csv``
(:mod:`fitting._batch_table`) and ``DIR/timeseries.png`` when items carry times.
Spectra and AERONET items are fitted one by one in the same process (their compiled
solvers are reused across items of equal shape).

Model choice (``model="auto"``): once per group, judged at the group's LOWEST sun on that
item's fitted samples. Groups are split into sun-zenith bands (``sun_band_deg``, default
15 deg), so the model serves suns at most one band higher; the forward model's error grows
toward a low sun (``benchmarks/results/node_sweep.md``), so a model that meets the tolerance
at the lowest sun of a band is, for the quadrature, at least as accurate for the band's
higher suns. Each result records the rule, the judged item and its sun (``model_choice``).

Resume: ``DIR/.batch/<id>.json`` holds each finished item's input key (the sha256 of its
data, scene and mask files and of every file the scene names (QE curves, bracket frames, flat
fields), kind, time and effective options) and its table rows; a rerun
skips the items whose key is unchanged and whose ``result.json`` exists. Results are written
when their chunk finishes, so an interrupt loses at most the chunks in flight.

Example:
    >>> table, results = fit_many("frames.csv", out="batch-out")      # doctest: +SKIP
    >>> table[["id", "status", "aod_550", "aod_550_std"]]             # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import pathlib
import time

import numpy as np

from ._errors import InputError
from ._files import file_sha256, write_json
from ._manifest import ManifestItem, files_named_in_scene, manifest_items

__all__ = ["fit_many", "input_key", "BatchTask", "run_task", "chunk_sizes", "DEFAULT_BATCH_SIZE", "DEFAULT_SUN_BAND_DEG"]

DEFAULT_BATCH_SIZE = 32
DEFAULT_SUN_BAND_DEG = 15.0


@dataclasses.dataclass
class BatchTask:
    """One unit of work for a worker: a chunk of one photo group (``kind="images"``) or one other item.

    images: prepared items, the group's model and choice facts, the padded row count; single: the manifest
    item and its effective options.
    """

    kind: str
    prepared: list = dataclasses.field(default_factory=list)
    model: object = None
    choice: dict | None = None
    choice_notes: tuple = ()
    rows: int = 0
    size: int = 0
    group: int = 0
    item: ManifestItem | None = None
    options: dict = dataclasses.field(default_factory=dict)
    argv: list | None = None

    @property
    def ids(self) -> list:
        return [p.item_id for p in self.prepared] if self.kind == "images" else [self.item.id]


def chunk_sizes(n_items: int, batch_size: int, multiple: int = 1) -> int:
    """The one chunk size of a group of ``n_items``: the group cut into ceil(n / batch_size) equal chunks,
    rounded up to a multiple of ``multiple`` (the device count); the last chunk is padded by repetition."""
    n_chunks = max(1, math.ceil(n_items / max(1, batch_size)))
    size = math.ceil(n_items / n_chunks)
    return math.ceil(size / multiple) * multiple


# ----------------------------------------------------------------------------- worker side

def run_task(task: BatchTask) -> list:
    """Fit one task; returns [(id, kind, FitResult or None, error line or None)] (worker side too)."""
    if task.kind == "images":
        return _run_images(task)
    from ._batch_single import run_single_item

    return run_single_item(task.item, task.options, task.argv)


def _run_images(task: BatchTask) -> list:
    import jax.numpy as jnp

    from ._batch_prepare import finish_image, fixed_and_start
    from ._batch_solve import pad_observation, solve_batch, stack_args
    from ._diagnostics import linearize
    from ._least_squares import make_args

    t0 = time.perf_counter()
    items = list(task.prepared)
    n_real = len(items)
    items += [items[-1]] * max(0, task.size - n_real)  # the chunk's one shape: pad with the last item
    solver = items[0].options.get("solver", "lm")
    max_steps = int(items[0].options.get("max_steps", 100))
    setups = [fixed_and_start(p.free, p.fixed) for p in items]
    obs = [pad_observation(p.obs, task.rows) for p in items]
    args = [make_args(o, fp, task.model, fixed_all) for o, (fp, fixed_all, _) in zip(obs, setups)]
    theta0 = np.stack([np.asarray(fp.theta_from_values(start)) for fp, _, start in setups])
    sols = solve_batch(stack_args(args), theta0, solver, max_steps=max_steps)
    args = [s.fit_args for s in sols]  # with multiple scattering: each with its expansion at its estimates
    ok = [s.success for s in sols]
    reweighted = list(ok)
    if any(ok):
        # sigma from the fitted values, then the whole chunk solved once more (one shape; failed items discarded)
        # (the per-item linearization the diagnostics compile anyway: no extra compile for a vmapped one)
        theta = np.stack([s.theta for s in sols])
        args2 = []
        for i, (p, a, (fp, fixed_all, _)) in enumerate(zip(items, args, setups)):
            if not ok[i]:
                args2.append(a)
                continue
            (pred, exposure), _ = linearize(jnp.asarray(theta[i]), a)
            used = np.asarray(a.obs.weight) > 0
            sigma = np.where(used, p.noise.sigma(np.asarray(exposure)[None, :] * np.asarray(pred), used), 1.0)
            args2.append(make_args(_with_sigma(a.obs, sigma), fp, task.model, fixed_all).with_ms_linear(a.ms_linear))
        sols2 = solve_batch(stack_args(args2), theta, solver, max_steps=max_steps)
        for i in range(len(items)):
            if ok[i]:
                args[i], sols[i] = sols2[i].fit_args, sols2[i]
    share = (time.perf_counter() - t0) / n_real
    out = []
    for i in range(n_real):
        p = items[i]
        try:
            res = finish_image(p, args[i], sols[i], theta0[i], model=args[i].model, choice=task.choice,
                               choice_notes=task.choice_notes, reweighted=reweighted[i], wall_share_s=share,
                               argv=task.argv)
            out.append((p.item_id, "image", res, None))
        except InputError as e:
            out.append((p.item_id, "image", None, str(e)))
    return out


def _with_sigma(obs, sigma):
    import equinox as eqx
    import jax.numpy as jnp

    return eqx.tree_at(lambda o: o.sigma, obs, jnp.asarray(sigma, obs.sigma.dtype))


# ----------------------------------------------------------------------------- main side

def input_key(item: ManifestItem, opts: dict) -> str:
    """The resume key of one item: sha256 over its data, scene and mask files, every file the scene names,
    its kind and time and the effective fit options (hex)."""
    h = hashlib.sha256()
    direct = [] if str(opts.get("direct", "auto")).lower() in ("auto", "none") else str(opts["direct"]).split(";")
    for path in (item.data, item.scene, opts.get("mask"), *files_named_in_scene(item.scene), *direct):
        h.update(file_sha256(path).encode() if path is not None and pathlib.Path(path).is_file() else b"-")
    h.update(json.dumps({"kind": item.kind, "time": item.time, "options": opts}, sort_keys=True, default=str).encode())
    return h.hexdigest()


def _as_items(items) -> list[ManifestItem]:
    if isinstance(items, (str, pathlib.Path)):
        return manifest_items(items)
    out = []
    for it in items:
        if isinstance(it, ManifestItem):
            out.append(it)
        else:
            d = dict(it)
            known = {"id", "kind", "data", "scene", "time"}
            out.append(ManifestItem(id=str(d["id"]), kind=d.get("kind", "image"), data=d.get("data"),
                                    scene=d.get("scene"), time=d.get("time"),
                                    options={k: v for k, v in d.items() if k not in known}))
    return out


def _item_time(item: ManifestItem, result) -> str | None:
    if item.time:
        return item.time
    if result is None:
        return None
    obs = result.observation
    if "sequence_start" in obs:
        return obs["sequence_start"]
    return (obs.get("scene") or {}).get("sun", {}).get("time")


def fit_many(items, out=None, *, options=None, batch_size: int = DEFAULT_BATCH_SIZE, workers: int = 0,
             scheduler: str | None = None, resume: bool = True, sun_band_deg: float | None = DEFAULT_SUN_BAND_DEG,
             progress: bool = False, argv=None):
    """Fit many skies: one model choice and one compiled solver per group, vectorized solves.

    Args:
        items: a manifest CSV, a case folder / folder of them / glob, or a list of
            :class:`~fitting._manifest.ManifestItem` or dicts (``id, kind, data, scene[, time]`` + options).
        out: output folder (``out/<id>/result.json``, ``results.parquet``, ``results.csv``,
            ``timeseries.png``); None: nothing written (no resume).
        options: default fit options for every item (:data:`fitting._manifest.OPTION_COLUMNS`);
            an item's own options override them.
        batch_size: most items per vectorized solve; workers: Dask workers of an embedded
            ``LocalCluster`` (0: in this process); scheduler: address of a running Dask scheduler.
        resume: skip items whose result exists for the same inputs and options.
        sun_band_deg: width of the sun-zenith bands a chosen model is shared within (None: one band).
        progress: a progress bar (tqdm) on stderr.

    Returns:
        (table, results): the pandas DataFrame of every item (also written) and {id: FitResult} of the
        items fitted in this run (resumed items are in the table only).
    """
    from ._batch_table import error_row, plot_time_series, table_frame, table_row, write_table

    from ._result import provenance

    if workers or scheduler:
        from ._dask import require_dask

        require_dask()  # one line naming the extra, before anything is read or compiled
    defaults = dict(options or {})
    items_source = items if isinstance(items, (str, pathlib.Path)) else f"{len(items)} items"
    items = _as_items(items)
    out = pathlib.Path(out) if out is not None else None
    rows: dict[str, list] = {}
    keys, todo = {}, []
    for it in items:
        opts = {**defaults, **it.options}
        if it.error is not None:
            rows[it.id] = [error_row(it.id, it.kind, it.error, time=it.time)]
            continue
        keys[it.id] = input_key(it, opts)
        done = _finished(out, it.id, keys[it.id]) if (out is not None and resume) else None
        if done is not None:
            rows[it.id] = done
        else:
            todo.append((it, opts))
    tasks, prep_errors = _plan(todo, batch_size, sun_band_deg, argv)
    for it, message in prep_errors:
        rows[it.id] = [error_row(it.id, it.kind, message, time=it.time)]
    by_id = {it.id: it for it, _ in todo}
    results = {}
    bar = _progress_bar(sum(len(t.ids) for t in tasks), progress)

    def record(task_out, task):
        for item_id in task.ids:
            rows[item_id] = []
        for item_id, kind, res, err in task_out:
            owner = item_id if item_id in by_id else _owner(item_id, task)
            it = by_id[owner]
            if res is None:
                rows[owner].append(error_row(item_id, kind, err, time=it.time))
                continue
            results[item_id] = res
            d = res.to_dict()
            if out is not None:
                write_json(out / item_id / "result.json", d)
            rows[owner].append(table_row(item_id, kind, d, time=_item_time(it, res), batch={"group": task.group}))
        if out is not None:
            for item_id in task.ids:
                write_json(out / ".batch" / f"{item_id}.json", {"input_key": keys[item_id], "rows": rows[item_id]})
        if bar is not None:
            bar.update(len(task.ids))

    try:
        if workers or scheduler:
            from ._dask import run_tasks_on_dask

            run_tasks_on_dask(tasks, record, run_task, n_workers=workers or None, scheduler=scheduler)
        else:
            for task in tasks:
                record(_guarded(task), task)
    finally:
        if bar is not None:
            bar.close()
        flat = [r for it in items for r in rows.get(it.id, [])]
        table = table_frame(flat)
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
            write_table(table, out)
            plot_time_series(table, out / "timeseries.png")
            write_json(out / "batch.json", {"source": str(items_source), "n_items": len(table),
                                            "n_errors": int(sum(r.get("status") == "error" for r in flat)),
                                            "n_fitted_this_run": len(results), "provenance": provenance(None, argv)})
    return table, results


def _guarded(task: BatchTask) -> list:
    """:func:`run_task`, with an unexpected error failing the task's items only (one line each)."""
    try:
        return run_task(task)
    except Exception as e:  # noqa: BLE001 - fault isolation: the batch goes on
        kind = "image" if task.kind == "images" else task.item.kind
        return [(i, kind, None, f"internal error: {type(e).__name__}: {' '.join(str(e).split())}") for i in task.ids]


def _owner(item_id: str, task: BatchTask) -> str:
    return task.item.id if task.item is not None else item_id


def _finished(out: pathlib.Path, item_id: str, key: str):
    marker = out / ".batch" / f"{item_id}.json"
    if not marker.is_file():
        return None
    try:
        saved = json.loads(marker.read_text())
    except (OSError, ValueError):
        return None
    if saved.get("input_key") != key:
        return None
    ids = [r["id"] for r in saved.get("rows", []) if r.get("status") != "error"]
    if not all((out / i / "result.json").is_file() for i in ids):
        return None
    return saved["rows"]


def _progress_bar(total: int, enabled: bool):
    if not enabled or total == 0:
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, unit="fit", desc="atmos-fit batch", smoothing=0.1)


def _plan(todo, batch_size: int, sun_band_deg, argv):
    """Prepare every item, group the photos, choose each group's model: (tasks, [(item, error)])."""
    from ._batch_prepare import group_key, prepare_image
    from ._batch_solve import n_batch_devices, padded_rows

    errors, groups, singles = [], {}, []
    for it, opts in todo:
        if it.kind != "image":
            singles.append(BatchTask(kind="single", item=it, options=opts, argv=argv))
            continue
        try:
            p = prepare_image(it.id, str(it.data), str(it.scene), opts)
        except InputError as e:
            errors.append((it, str(e)))
            continue
        rows = padded_rows(p.obs.observed.shape[0])
        groups.setdefault(group_key(p, rows, sun_band_deg), []).append(p)
    tasks = []
    for g, (key, members) in enumerate(groups.items()):
        try:
            model, choice, notes = _group_model(members, sun_band_deg)
        except InputError as e:
            errors += [(next(it for it, _ in todo if it.id == p.item_id), str(e)) for p in members]
            continue
        size = chunk_sizes(len(members), batch_size, n_batch_devices())
        for start in range(0, len(members), size):
            tasks.append(BatchTask(kind="images", prepared=members[start:start + size], model=model, choice=choice,
                                   choice_notes=notes, rows=key[0], size=size, group=g, argv=argv))
    return tasks + singles, errors


def _group_model(members, sun_band_deg):
    """(model, choice facts or None, notes) of a group: auto models judged at the group's lowest sun."""
    from ._model_choice import auto_model

    first = members[0]
    if not first.auto:
        return first.base, None, ()
    judged = max(members, key=lambda p: p.sun_zenith_deg)
    mdl, choice = auto_model(first.base, judged.scene_facts, multiple_scattering=first.ms_mode,
                             where="of the fitted samples")
    band = f"within a {sun_band_deg:g} deg sun-zenith band" if sun_band_deg else "whatever their suns"
    rule = (f"batch: one model for the {len(members)} items of this group ({band}), chosen at its lowest sun "
            f"(item {judged.item_id!r}, sun zenith {judged.sun_zenith_deg:.1f} deg) on that item's fitted samples")
    choice = dict(choice, batch_rule=rule, judged_item=judged.item_id,
                  judged_sun_zenith_deg=judged.sun_zenith_deg, group_size=len(members))
    return mdl, choice, (choice["note"], rule)
