"""A render's parts called from threads: XLA on CPU runs a ``lax.map``'s tiles on one core.

Its CPU client runs calls made from different threads at once (calls made one after another from one
thread do not overlap), so ``atmos_jax.render`` and ``render_directions`` cut a large image into one
part per core and call the parts from a kept pool of threads (``call_in_threads``). A program's first
render calls its parts one after another, so that it compiles once; the threads take the caller's
``jax_enable_x64``. Off the CPU, and with ``threads=1``, every part is called from the caller's thread.

Example:
    >>> n_parts(1000, None)   # small images stay one call
    1
"""

from __future__ import annotations

import concurrent.futures
import os
import threading

import jax
import jax.numpy as jnp

__all__ = ["MIN_PART_PIXELS", "call_in_threads", "check_threads", "most_threads", "n_parts", "program_signature"]

#: On CPU, a render is cut into one part per core when every part has at least this many pixels (below, a
#: thread's start and the parts' joining weigh against a frame of a few ms).
MIN_PART_PIXELS = 32768


def _cores() -> int:
    """The cores a render's parts may run on: those this process may use, on CPU; 1 off the CPU (a GPU's calls
    are asynchronous already)."""
    if jax.default_backend() != "cpu":
        return 1
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def most_threads(threads: int | None) -> int:
    """The threads a render's parts may be called from: ``threads``, or one per core (None); 1 off the CPU."""
    return 1 if _cores() == 1 else (_cores() if threads is None else int(threads))


def n_parts(n_pixels: int, threads: int | None) -> int:
    """How many parts ``render_directions`` cuts ``n_pixels`` directions into: one per thread
    (``most_threads``), at least ``MIN_PART_PIXELS`` each."""
    return int(max(1, min(most_threads(threads), int(n_pixels) // MIN_PART_PIXELS)))


def check_threads(threads) -> None:
    """Raise ``ValueError`` unless ``threads`` is None (one per core) or a positive integer."""
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int) or threads < 1):
        raise ValueError(f"threads must be a positive integer or None (one per core), got {threads!r}")


#: The programs (by ``program_signature``) a render has called in this process: their next renders' parts
#: run in threads; a program's first render calls its parts one after another from the caller's thread (they
#: compile it once: calls from several threads at the first would each compile it).
_CALLED: set = set()


def program_signature(static: tuple, arrays) -> tuple:
    """What sets a render's radiance program: ``static`` (hashable: the model, sizes), the structure, shapes and
    dtypes of the leaves of ``arrays`` (a pytree of the array arguments) and ``jax_enable_x64``."""
    leaves, treedef = jax.tree_util.tree_flatten(arrays)
    return static + (str(treedef), tuple((jnp.shape(x), str(jnp.result_type(x))) for x in leaves),
                     bool(jax.config.jax_enable_x64))


def call_in_threads(calls, threads: int | None, signature):
    """The results of the zero-argument ``calls`` (the parts of a render, all one program, whose
    ``program_signature`` the zero-argument ``signature`` gives: computed only when there are parts to run in
    threads): called from up to ``threads`` threads at once (None: one per core), each under this thread's
    ``jax_enable_x64`` (JAX's configuration contexts are per thread); one after another from this thread off the
    CPU, with ``threads=1`` and at the program's first render in this process (``_CALLED``)."""
    if len(calls) == 1 or most_threads(threads) == 1:
        return [call() for call in calls]
    key = signature()
    if key not in _CALLED:
        out = [call() for call in calls]
        _CALLED.add(key)
        return out
    x64 = bool(jax.config.jax_enable_x64)

    def run(call):
        with jax.enable_x64(x64):
            return jax.block_until_ready(call())

    # each call from a pool thread, waited for there (a call made from this thread, returning before its work is
    # done, did not overlap with the others: ad hoc)
    pool = _thread_pool(min(len(calls), most_threads(threads)))
    return [f.result() for f in [pool.submit(run, call) for call in calls]]


_POOL: list = []  # [the pool, its size]: kept, as JAX's first call from a new thread costs more than later ones
_POOL_LOCK = threading.Lock()


def _thread_pool(size: int) -> concurrent.futures.ThreadPoolExecutor:
    """A pool of at least ``size`` threads, kept for later renders (idle threads cost nothing; a forked child
    starts without it: ``os.register_at_fork`` below). A larger pool replaces a smaller one without shutting
    it down: a render in another thread may still be submitting to it (its idle threads end with it)."""
    with _POOL_LOCK:
        if not _POOL or _POOL[1] < size:
            _POOL[:] = [concurrent.futures.ThreadPoolExecutor(size, thread_name_prefix="atmos-jax-render"), size]
        return _POOL[0]


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_POOL.clear)
