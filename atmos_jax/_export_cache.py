"""A persistent cache of traced programs: a second process skips tracing and lowering (``persistent_call``).

JAX's persistent compilation cache (``jax_compilation_cache_dir``) stores the
XLA executables, but a new process still traces and lowers every jitted
function before it can look one up: for a photo fit with multiple
scattering that is 20-30 s of Python (the solver's while loop, the JVPs and
the model choice's candidates), far more than loading the executables.
``persistent_call(fn, *args)`` exports ``fn`` once with ``jax.export``
(StableHLO, serialized next to the compilation cache, in
``<cache dir>/atmos-jax-export``) and calls the deserialized program; a later
process with the same code, library versions, static arguments and input
shapes deserializes it instead of tracing (milliseconds), and its compile
then hits the compilation cache.

The key of a program: the function's module and qualified name, a hash of
the source of the ``atmos_jax`` and ``fitting`` packages, the versions of
jax, jaxlib, equinox, optimistix and lineax, ``jax_enable_x64``, the backend,
the structure and static (non-array) leaves of the arguments (their text,
with memory addresses removed) and the shape and dtype of every array leaf.
Without a compilation cache directory (the library's default: only the
``atmos-fit`` CLI sets one) the call is a plain ``equinox.filter_jit``, so
library users see no files written.

``fn`` must return an array or a tuple of arrays (exported programs carry
no Python pytree types back); it is called as ``fn(*args)`` with the array
leaves traced and every other leaf static.

Example:
    >>> import jax.numpy as jnp
    >>> def scaled(x, factor):
    ...     return x * factor
    >>> [float(x) for x in persistent_call(scaled, jnp.arange(3.0), 2.0)]
    [0.0, 2.0, 4.0]
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import os
import pathlib
import re
import tempfile

import equinox as eqx
import jax

__all__ = ["persistent_call", "export_cache_dir", "forget_loaded_programs", "source_fingerprint", "is_traced"]

_LOADED: dict = {}  # key -> the jitted call of the deserialized program (one per process)
_ADDRESS = re.compile(r" at 0x[0-9a-fA-F]+")
_LIBRARIES = ("jax", "jaxlib", "equinox", "optimistix", "lineax")


def export_cache_dir() -> pathlib.Path | None:
    """Where exported programs are kept: ``<jax_compilation_cache_dir>/atmos-jax-export``; None when no cache is set."""
    base = jax.config.jax_compilation_cache_dir
    if not base:
        return None
    return pathlib.Path(base) / "atmos-jax-export"


@functools.lru_cache(maxsize=1)
def source_fingerprint() -> str:
    """SHA-256 of the sources and data tables of the ``atmos_jax`` and ``fitting`` packages and of the library versions."""
    h = hashlib.sha256()
    here = pathlib.Path(__file__).resolve().parent
    for package in (here, here.parent / "fitting"):
        # the sources and the tables they read (a rebuilt Mie table changes the programs' constants)
        paths = set(package.rglob("*.py")) | {p for p in (package / "data").glob("*") if p.is_file()}
        for path in sorted(paths):
            h.update(str(path.relative_to(package.parent)).encode())
            h.update(path.read_bytes())
    for name in _LIBRARIES:
        try:
            h.update(f"{name}={importlib.metadata.version(name)}".encode())
        except importlib.metadata.PackageNotFoundError:
            h.update(f"{name}=?".encode())
    return h.hexdigest()


def _program_key(fn, dynamic, static) -> str:
    leaves, treedef = jax.tree_util.tree_flatten(dynamic)
    avals = [(tuple(x.shape), str(x.dtype), bool(getattr(x, "weak_type", False))) for x in leaves]
    text = "|".join([
        f"{fn.__module__}.{fn.__qualname__}", source_fingerprint(), str(bool(jax.config.jax_enable_x64)),
        jax.default_backend(), _ADDRESS.sub("", repr(treedef)), _ADDRESS.sub("", repr(static)), repr(avals),
    ])
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def _flat_program(fn, static, treedef):
    def flat(*leaves):
        dynamic = jax.tree_util.tree_unflatten(treedef, leaves)
        out = fn(*eqx.combine(dynamic, static))
        return tuple(out) if isinstance(out, tuple) else (out,)

    return _named(flat, fn)


def _write_atomic(path: pathlib.Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".bin")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        pathlib.Path(tmp).unlink(missing_ok=True)
        raise


#: LAPACK kernels (linear solves in the optimizers) have no cross-version guarantee; the key holds the
#: jaxlib version and the backend, so a program is only ever read back by the build that wrote it
_LAPACK_ROUTINES = ("geqrf", "orgqr", "ormqr", "ungqr", "unmqr", "potrf", "getrf", "gesdd", "gesvd", "syevd",
                    "heevd", "trsm", "gees", "geev", "gehrd", "geqp3", "gtsv", "sytrd", "hetrd")
_CUSTOM_CALL = re.compile(r"custom_call @([A-Za-z0-9_]+)")


def _export(flat, specs):
    targets = {f"lapack_{t}{r}_ffi" for t in "sdcz" for r in _LAPACK_ROUTINES}
    for _ in range(4):
        checks = [jax.export.DisabledSafetyCheck.custom_call(t) for t in sorted(targets)]
        try:
            return jax.export.export(jax.jit(flat), disabled_checks=checks)(*specs)
        except ValueError as e:  # another kernel without guarantees: allow it too (same build, see above)
            more = set(_CUSTOM_CALL.findall(str(e))) - targets
            if "custom calls" not in str(e) or not more:
                raise
            targets |= more
    raise RuntimeError("could not export the program: too many custom calls without compatibility guarantees")


def _load_or_export(fn, dynamic, static, key: str, folder: pathlib.Path, compiler_options):
    leaves, treedef = jax.tree_util.tree_flatten(dynamic)
    path = folder / f"{key}.bin"
    exported = None
    specs = [jax.ShapeDtypeStruct(x.shape, x.dtype, weak_type=getattr(x, "weak_type", False)) for x in leaves]
    if path.exists():
        try:
            exported = jax.export.deserialize(bytearray(path.read_bytes()))
        except Exception:  # a damaged or foreign file: export again and overwrite it
            exported = None
    if exported is None:
        exported = _export(_flat_program(fn, static, treedef), specs)
        try:
            _write_atomic(path, bytes(exported.serialize()))
        except OSError:  # a read-only cache: the program still runs, it is just not kept
            pass
    single = len(exported.out_avals) == 1
    # compiled ahead of time for these shapes: a jit of ``exported.call`` would compile again when the
    # inputs' placement differs (an exported program's outputs are committed to a device, fresh arrays are not)
    call = jax.jit(_named(exported.call, fn), compiler_options=compiler_options).lower(*specs).compile()
    return call, single


def _named(call, fn):
    """``call`` under ``fn``'s name: JAX's compile logs and events (``JAX_LOG_COMPILES``, ``jax.monitoring``'s
    ``fun_name``) then say which program compiled, not ``call``."""
    def program(*leaves):
        return call(*leaves)

    program.__name__ = program.__qualname__ = getattr(fn, "__name__", "program")
    return program


def _jitted_in_memory(fn, dynamic, static, compiler_options):
    """A jit of the flat program kept for this process only (no cache directory, compiler options given)."""
    _, treedef = jax.tree_util.tree_flatten(dynamic)
    returned = {}

    def flat(*leaves):
        out = fn(*eqx.combine(jax.tree_util.tree_unflatten(treedef, leaves), static))
        returned["single"] = not isinstance(out, tuple)
        return tuple(out) if isinstance(out, tuple) else (out,)

    jitted = jax.jit(_named(flat, fn), compiler_options=compiler_options)

    def call(*leaves):
        out = jitted(*leaves)
        return out[0] if returned["single"] else tuple(out)

    return call, None  # None: the call returns fn's own structure


def is_traced(tree) -> bool:
    """Whether a leaf of ``tree`` is a tracer: the caller runs under a transformation (``jax.grad``, ``vmap``,
    an outer ``jit``), where programs kept for concrete inputs do not apply."""
    return any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(tree))


def persistent_call(fn, *args, compiler_options: dict | None = None):
    """``fn(*args)`` compiled once per (code, static arguments, shapes) and kept across processes.

    Array leaves of ``args`` are traced, every other leaf is static (as in
    ``equinox.filter_jit``). With a JAX compilation cache directory set, the
    traced program is exported and serialized (see the module docstring) so a
    second process skips tracing; without one, and under a transformation (``jax.grad``
    of a caller, ``vmap``, an outer ``jit``), this is ``equinox.filter_jit(fn)(*args)``.

    Args:
        fn: a module-level function returning an array or a tuple of arrays.
        *args: its arguments (pytrees; arrays dynamic, the rest static and hashable by their text).
        compiler_options: XLA options for this program's compile (e.g.
            ``{"xla_backend_optimization_level": 0}`` for programs run once, where compiling
            costs more than running: the model choice's candidates).

    Returns:
        What ``fn`` returns (an array, or a tuple of arrays).
    """
    folder = export_cache_dir()
    if folder is None and compiler_options is None:
        return _filter_jitted(fn)(*args)
    dynamic, static = eqx.partition(args, eqx.is_array)
    if is_traced(dynamic):
        # inside a transformation (grad, vmap, an outer jit): the caller's own trace compiles it all;
        # the programs kept on disk are compiled ahead of time for concrete inputs
        return _filter_jitted(fn)(*args)
    key = _program_key(fn, dynamic, static)
    options_key = (key, folder, repr(sorted((compiler_options or {}).items())))
    entry = _LOADED.get(options_key)
    if entry is None:
        if folder is None:
            entry = _jitted_in_memory(fn, dynamic, static, compiler_options)
        else:
            try:
                entry = _load_or_export(fn, dynamic, static, key, folder, compiler_options)
            except Exception:  # a program jax cannot export (or serialize): compile it the ordinary way
                entry = (None, None)
        _LOADED[options_key] = entry
    call, single = entry
    if call is None:
        return _filter_jitted(fn)(*args)
    out = call(*jax.tree_util.tree_leaves(dynamic))
    if single is None:
        return out
    return out[0] if single else tuple(out)


@functools.lru_cache(maxsize=None)
def _filter_jitted(fn):
    return eqx.filter_jit(fn)


def forget_loaded_programs() -> None:
    """Forget the programs loaded in this process (the next call reads them from disk, as a new process would)."""
    _LOADED.clear()

