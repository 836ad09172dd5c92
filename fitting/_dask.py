"""Batch tasks on Dask distributed: an embedded ``LocalCluster`` or a running scheduler.

Each :class:`~fitting._batch.BatchTask` (a chunk of one shape group, or one spectrum /
AERONET item) is submitted as one Dask task; the groups are formed before distribution, so
a worker compiles each shape's solver once and keeps it for the later chunks it gets (the
jitted solver lives at module level in the worker process). Workers are processes with one
thread each (JAX's own threads do the arithmetic). float64 and the persistent JAX
compilation cache (``ATMOS_JAX_CACHE``, default ``~/.cache/atmos-jax/jax``: shared when the
workers share a disk) are set up on every worker by a worker plugin, before any task's data
are unpickled. dask[distributed] is an optional dependency (``pip install atmos-jax[batch]``),
imported only here.

Example:
    >>> run_tasks_on_dask(tasks, record, run_task, n_workers=2)          # doctest: +SKIP
"""

from __future__ import annotations

import os

from ._errors import InputError

try:  # the plugin's base class; without distributed the module still imports (require_dask says what to do)
    from distributed.diagnostics.plugin import WorkerPlugin as _PluginBase
except ImportError:  # pragma: no cover - the batch extra not installed
    _PluginBase = object

__all__ = ["run_tasks_on_dask", "X64Plugin", "require_dask"]


def require_dask():
    """The ``distributed`` module, or a one-line InputError naming the extra to install."""
    try:
        import distributed
    except ImportError:
        raise InputError("Dask distributed is not installed (needed for --workers N / --scheduler)",
                         "pip install 'atmos-jax[batch]', or give --workers 0 to fit in this process") from None
    return distributed


def _worker_setup(cache: str | None) -> None:
    import jax

    jax.config.update("jax_enable_x64", True)
    if cache and cache.lower() != "none":
        try:
            os.makedirs(cache, exist_ok=True)
            jax.config.update("jax_compilation_cache_dir", cache)
            # every program, also the many small ones (dozens, ~0.1 s each to compile, ms to read back)
            jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        except (OSError, AttributeError):
            pass


class X64Plugin(_PluginBase):
    """Dask worker plugin: float64 and the persistent compilation cache on each worker at start-up."""

    name = "atmos-jax-x64"

    def __init__(self, cache: str | None):
        self.cache = cache

    def setup(self, worker):
        _worker_setup(self.cache)

    def teardown(self, worker):
        pass


def _run(run, task):
    _worker_setup(None)  # float64 is a no-op when set; a worker started without the plugin gets it here
    return run(task)


def run_tasks_on_dask(tasks, record, run, *, n_workers: int | None = None, scheduler: str | None = None) -> None:
    """Run ``run(task)`` for each of ``tasks`` on Dask, calling ``record(output, task)`` in this process as each
    one finishes (``run``: a module-level function, pickled by reference).

    Args:
        n_workers: workers of an embedded ``LocalCluster`` (None: the machine's cores).
        scheduler: address of a running scheduler (``tcp://host:8786``); then ``n_workers`` is ignored.
    """
    distributed = require_dask()
    import pathlib

    cache = os.environ.get("ATMOS_JAX_CACHE", str(pathlib.Path.home() / ".cache" / "atmos-jax" / "jax"))
    cluster = None
    if scheduler:
        client = distributed.Client(scheduler)
    else:
        n = int(n_workers or os.cpu_count() or 1)
        cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                           dashboard_address=None, silence_logs=40)
        client = distributed.Client(cluster)
    try:
        client.register_plugin(X64Plugin(cache), name=X64Plugin.name)
        futures = {client.submit(_run, run, t, pure=False, key=f"atmos-batch-{i}"): t for i, t in enumerate(tasks)}
        for future in distributed.as_completed(futures):
            task = futures[future]
            try:
                output = future.result()
            except Exception as e:  # noqa: BLE001 - a failed task fails its items only
                output = [(i, "image" if task.kind == "images" else task.item.kind, None,
                           f"internal error on the worker: {type(e).__name__}: {' '.join(str(e).split())}")
                          for i in task.ids]
            record(output, task)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
