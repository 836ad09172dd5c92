"""MCMC posterior sampling with emcee (affine-invariant ensemble), resumable via HDF5.

The log-probability is jitted and vmapped over walkers and returns float64
NumPy, for ``emcee.EnsembleSampler(..., vectorize=True)``. For a fit it is

    log p(theta) = log prior(theta) - 0.5 * sum(residuals(theta)^2) / s2

with the prior uniform in each parameter's box coordinate (log-uniform in c;
:meth:`FreeParameters.log_prior` adds the logistic's Jacobian), the exposure
profiled out (a profile likelihood) and ``s2`` the reduced chi-square at the
least-squares optimum when the noise is not calibrated (else 1), so that the
posterior width matches the least-squares errors' convention.

Walkers start in a small Gaussian ball (1e-3 of the Gauss-Newton std) around
the optimum. The summary reports median and 16/84 % quantiles, the mean
acceptance fraction and the integrated autocorrelation time
(``get_autocorr_time(tol=0)``), warning when the chain is shorter than 50 tau.

The chain file (``chain_path``, e.g. ``chain.h5``) has emcee's HDF5 layout
(``emcee.backends.HDFBackend(path, name="mcmc", read_only=True)`` reads it) but
is written as *snapshots*: the sampler keeps the chain in memory
(:class:`SnapshotBackend`) and, every ``snapshot_seconds`` (default
:data:`SNAPSHOT_SECONDS`; longer when a write takes long), at the end and on any
exception, writes the whole chain to a temporary file in the same folder and
``os.replace``-s it onto ``chain_path``. The file is therefore always complete and
never held open by the sampler: a reader (``h5py.File(path, "r")``, a plotting
script) may open it at any time during the run and sees the last snapshot,
without an HDF5 file-lock clash or a torn file (no ``HDF5_USE_FILE_LOCKING``
setting is needed). Calling again with the same file continues the chain
(``resume=True``: same walkers and parameter count, else :class:`InputError`),
with the random state saved at the last step, so interrupted-then-resumed gives
the very chain an uninterrupted run gives. A ``KeyboardInterrupt`` during
sampling flushes every completed step to the file and is re-raised as
:class:`SamplingInterrupted` (a ``KeyboardInterrupt``) saying how many steps are
saved: no completed step is lost.

Beside the HDF5 chain, every run also writes an ArviZ NetCDF file
(``posterior.nc`` next to ``chain.h5``; see :func:`write_netcdf`): ArviZ's
emcee converter, after the summary's burn-in (no thinning), one variable per
free parameter named as the parameter and holding its *physical* value (the
``transform`` of the summary; the solver coordinates stay in ``chain.h5``),
walkers as ArviZ chains. ``arviz.from_netcdf("posterior.nc")`` then
``arviz.summary`` / ``arviz.rhat`` / ``arviz.ess`` work on it.

Example:
    >>> summary, sampler = run_emcee(log_prob, theta0, n_walkers=16, n_steps=500,
    ...                              chain_path="chain.h5")          # doctest: +SKIP
    >>> summary["netcdf_file"]                                        # doctest: +SKIP
    'posterior.nc'
"""

from __future__ import annotations

import os
import pathlib
import time
import warnings

import emcee
import equinox as eqx
import h5py
import jax
import jax.numpy as jnp
import numpy as np

from ._errors import InputError
from ._least_squares import FitArgs, residuals, sum_of_squares

__all__ = ["log_probability", "batched_log_probability", "run_emcee", "summarize_chain", "write_netcdf",
           "default_netcdf_path", "MIN_TAU_MULTIPLE", "SNAPSHOT_SECONDS", "SnapshotBackend", "SamplingInterrupted",
           "ensemble_size", "chain_shape", "write_chain_file", "read_chain_file"]

MIN_TAU_MULTIPLE = 50
#: seconds between two snapshots of the chain file (at least 10x the last write's duration)
SNAPSHOT_SECONDS = 10.0


def log_probability(theta, args: FitArgs, chi2_scale):
    """Log posterior (up to a constant) of one theta for a fit (module level)."""
    r = residuals(theta, args)
    lp = args.free.log_prior(theta) - 0.5 * sum_of_squares(r) / chi2_scale
    return jnp.where(jnp.isfinite(lp), lp, -jnp.inf)


_batched = eqx.filter_jit(jax.vmap(log_probability, in_axes=(0, None, None)))


def batched_log_probability(args: FitArgs, chi2_scale: float = 1.0):
    """A ``f(thetas (W, n)) -> (W,) float64 numpy`` for ``emcee`` with ``vectorize=True``."""
    scale = jnp.asarray(chi2_scale, jnp.result_type(float))

    def f(thetas):
        return np.asarray(_batched(jnp.asarray(thetas), args, scale), dtype=np.float64)

    return f


def ensemble_size(n_walkers: int, ndim: int) -> int:
    """The walkers :func:`run_emcee` really uses: at least ``2 ndim + 2``, and even.

    >>> ensemble_size(4, 3), ensemble_size(33, 2)
    (8, 34)
    """
    n = max(int(n_walkers), 2 * int(ndim) + 2)
    return n + n % 2


class SamplingInterrupted(KeyboardInterrupt):
    """A ``KeyboardInterrupt`` during :func:`run_emcee`, raised after the completed steps were saved.

    Attributes: ``chain_path`` (the file), ``n_saved`` (steps the file holds), ``n_done`` and
    ``n_requested`` (steps of this call done / asked for).
    """

    def __init__(self, chain_path, n_saved: int, n_done: int, n_requested: int):
        self.chain_path, self.n_saved, self.n_done, self.n_requested = chain_path, n_saved, n_done, n_requested
        super().__init__(f"MCMC interrupted after {n_done} of {n_requested} steps; {chain_path} holds "
                         f"{n_saved} steps (every completed step)")


def write_chain_file(backend, path, name: str = "mcmc") -> pathlib.Path:
    """Write an emcee in-memory ``Backend``'s chain to ``path`` atomically, in ``HDFBackend``'s layout.

    The file is written under a temporary name in the same folder, synced, then
    ``os.replace``-d onto ``path``: a reader never sees a partial file, and one that holds
    the old file open keeps reading the old snapshot. Datasets stay resizable, so
    ``emcee.backends.HDFBackend(path, name)`` may also continue the chain in place.
    """
    path = pathlib.Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    it = int(backend.iteration)
    nwalkers, ndim = int(backend.nwalkers), int(backend.ndim)
    try:
        with h5py.File(tmp, "w") as f:
            g = f.create_group(name)
            g.attrs.update({"version": emcee.__version__, "nwalkers": nwalkers, "ndim": ndim,
                            "has_blobs": backend.blobs is not None, "iteration": it})
            g.create_dataset("accepted", data=np.asarray(backend.accepted))
            g.create_dataset("chain", data=backend.chain[:it], maxshape=(None, nwalkers, ndim))
            g.create_dataset("log_prob", data=backend.log_prob[:it], maxshape=(None, nwalkers))
            if backend.blobs is not None:
                g.create_dataset("blobs", data=backend.blobs[:it], maxshape=(None, nwalkers))
            for i, v in enumerate(backend.random_state or ()):
                g.attrs[f"random_state_{i}"] = v
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def read_chain_file(path, name: str = "mcmc"):
    """An emcee in-memory ``Backend`` holding the chain of an HDF5 chain file (``HDFBackend`` layout).

    Raises :class:`InputError` (one line) when the file is missing or not an emcee chain.
    """
    backend = emcee.backends.Backend()
    try:
        with h5py.File(path, "r") as f:
            g = f[name]
            it = int(g.attrs["iteration"])
            backend.reset(int(g.attrs["nwalkers"]), int(g.attrs["ndim"]))
            backend.chain = np.asarray(g["chain"][:it], dtype=backend.dtype)
            backend.log_prob = np.asarray(g["log_prob"][:it], dtype=backend.dtype)
            backend.accepted = np.asarray(g["accepted"][...], dtype=backend.dtype)
            if g.attrs.get("has_blobs", False) and "blobs" in g:
                backend.blobs = np.asarray(g["blobs"][:it])
            state = [v for k, v in sorted(g.attrs.items()) if k.startswith("random_state_")]
    except (OSError, KeyError, ValueError) as e:
        raise InputError(f"chain file {path} is not a readable emcee chain ({type(e).__name__}: {e})",
                         "delete it (or start a new chain), or give another chain file") from None
    backend.iteration = it
    backend.random_state = tuple(state) if state else None
    return backend


def chain_shape(path, name: str = "mcmc") -> tuple[int, int, int]:
    """``(walkers, parameters, steps)`` of a chain file, read without loading the chain (InputError if unreadable)."""
    try:
        with h5py.File(path, "r") as f:
            a = f[name].attrs
            return int(a["nwalkers"]), int(a["ndim"]), int(a["iteration"])
    except (OSError, KeyError, ValueError) as e:
        raise InputError(f"chain file {path} is not a readable emcee chain ({type(e).__name__}: {e})",
                         "delete it (or start a new chain), or give another chain file") from None


class SnapshotBackend(emcee.backends.Backend):
    """emcee's in-memory backend that also writes its chain to ``path`` (:func:`write_chain_file`)
    every ``every_s`` seconds (at least 10x the last write's duration) and on :meth:`flush`."""

    def __init__(self, path, every_s: float = SNAPSHOT_SECONDS, name: str = "mcmc"):
        super().__init__()
        self.path, self.every_s, self.name = pathlib.Path(path), float(every_s), name
        self.due = time.monotonic() + self.every_s
        self.failed = None

    def save_step(self, state, accepted):
        super().save_step(state, accepted)
        if time.monotonic() >= self.due:
            try:
                self.flush()
            except OSError as e:        # e.g. a reader holding the file on Windows: the next snapshot retries
                self.failed = e
                self.due = time.monotonic() + self.every_s

    def flush(self) -> pathlib.Path:
        """Write the chain now (atomically); return the path."""
        t = time.monotonic()
        write_chain_file(self, self.path, self.name)
        now = time.monotonic()
        self.due = now + max(self.every_s, 10.0 * (now - t))
        return self.path


def _open_backend(chain_path, n_walkers: int, ndim: int, resume: bool, every_s: float):
    if chain_path is None:
        return emcee.backends.Backend(), False
    path = pathlib.Path(chain_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    backend = SnapshotBackend(path, every_s)
    if resume and path.exists():
        old = read_chain_file(path)
        if old.iteration > 0:
            if (old.nwalkers, old.ndim) != (n_walkers, ndim):
                raise InputError(f"chain file {path} holds {old.nwalkers} walkers x {old.ndim} parameters, "
                                 f"not {n_walkers} x {ndim}",
                                 f"resume with n_walkers={old.nwalkers} and the same free parameters, or "
                                 "resume=False to start a new chain")
            backend.reset(n_walkers, ndim)
            for key in ("chain", "log_prob", "accepted", "blobs", "iteration", "random_state"):
                setattr(backend, key, getattr(old, key))
            return backend, True
    backend.reset(n_walkers, ndim)
    backend.flush()                       # a fresh (empty) chain replaces any old file at once
    return backend, False


def run_emcee(log_prob_fn, theta0, *, n_walkers: int = 32, n_steps: int = 1000, ball_scale=1e-3,
              chain_path=None, resume: bool = True, seed: int = 0, progress: bool = True, discard: int | None = None,
              transform=None, names=None, netcdf_path=None, snapshot_seconds: float | None = None):
    """Run (or continue) an emcee ensemble and summarise it.

    Args:
        log_prob_fn: ``(W, n) -> (W,)`` float64 numpy (vectorised).
        theta0: (n,) centre of the initial ball (ignored when resuming a chain).
        n_walkers: walkers (at least 2 n + 2 and even: raised if smaller, :func:`ensemble_size`).
        n_steps: steps to run in this call, >= 1 (a resumed chain grows by this many).
        ball_scale: scalar or (n,) standard deviation of the initial ball.
        chain_path: HDF5 file for the chain (None: in memory), written as atomic snapshots.
        resume: continue the chain in ``chain_path`` when it holds one (same walkers and
            parameter count, else :class:`InputError`); False: start a new chain (replacing the file).
        seed: RNG seed (initial ball and the sampler's moves).
        progress: emcee's tqdm progress bar.
        discard: burn-in steps dropped from the summary (default: a quarter of the chain).
        transform: maps a (S, n) theta sample to physical values (S, n) for the summary.
        names: parameter names for the summary (and the NetCDF variables).
        netcdf_path: where to write the ArviZ NetCDF posterior. None (default): beside
            ``chain_path`` (:func:`default_netcdf_path`, ``posterior.nc`` for ``chain.h5``), nothing
            when the chain is in memory; False: never; a path: there.
        snapshot_seconds: seconds between snapshots of the chain file (default :data:`SNAPSHOT_SECONDS`;
            0: after every step).

    Returns:
        (summary dict, emcee.EnsembleSampler). The summary's ``netcdf_file`` is the NetCDF
        file's name (None when none was written).

    Raises:
        SamplingInterrupted: on ``KeyboardInterrupt`` during sampling, after saving every completed step.
    """
    theta0 = np.asarray(theta0, float)
    ndim = theta0.size
    if int(n_steps) < 1 or int(n_walkers) < 1:
        raise ValueError(f"n_steps ({n_steps}) and n_walkers ({n_walkers}) must be >= 1")
    n_walkers = ensemble_size(n_walkers, ndim)
    every = SNAPSHOT_SECONDS if snapshot_seconds is None else snapshot_seconds
    backend, resumed = _open_backend(chain_path, n_walkers, ndim, resume, every)
    rng = np.random.default_rng(seed)
    sampler = emcee.EnsembleSampler(n_walkers, ndim, log_prob_fn, vectorize=True, backend=backend)
    sampler.random_state = np.random.RandomState(seed).get_state()  # reproducible moves (a resumed chain: its own)
    if resumed:
        start = None
    else:
        start = theta0[None, :] + np.asarray(ball_scale, float) * rng.standard_normal((n_walkers, ndim))
    before, wrapped = backend.iteration, sampler.log_prob_fn
    sampler.log_prob_fn = log_prob_fn      # not emcee's wrapper, which prints a traceback for any exception (Ctrl-C)
    try:
        sampler.run_mcmc(start, int(n_steps), progress=progress)
        if chain_path is not None:
            backend.flush()
    except BaseException as e:
        if chain_path is None:
            raise
        backend.flush()                   # every completed step, whatever stopped the run
        if isinstance(e, KeyboardInterrupt):
            raise SamplingInterrupted(chain_path, backend.iteration, backend.iteration - before, int(n_steps)) from None
        raise
    finally:
        sampler.log_prob_fn = wrapped      # ArviZ's converter reads its args
    summary = summarize_chain(sampler, discard=discard, transform=transform, names=names)
    summary["resumed"] = resumed
    summary["chain_file"] = os.path.basename(str(chain_path)) if chain_path is not None else None
    if netcdf_path is None:
        netcdf_path = default_netcdf_path(chain_path) if chain_path is not None else False
    summary["netcdf_file"] = None
    if netcdf_path is not False:
        written = write_netcdf(sampler, netcdf_path, names=summary["parameters"].keys(),
                               discard=summary["discard"], transform=transform,
                               attrs={"chain_file": summary["chain_file"] or ""})
        summary["netcdf_file"] = written.name
    return summary, sampler


def default_netcdf_path(chain_path) -> pathlib.Path:
    """The NetCDF posterior beside an HDF5 chain: ``posterior.nc`` for ``chain.h5``, else ``<stem>_posterior.nc``.

    >>> default_netcdf_path("out/chain.h5").as_posix(), default_netcdf_path("out/c.h5").as_posix()
    ('out/posterior.nc', 'out/c_posterior.nc')
    """
    p = pathlib.Path(chain_path)
    return p.with_name("posterior.nc" if p.stem == "chain" else f"{p.stem}_posterior.nc")


def write_netcdf(sampler, path, *, names=None, discard: int = 0, thin: int = 1, transform=None,
                 attrs=None) -> pathlib.Path:
    """Write an emcee sampler's chain as an ArviZ NetCDF file (h5netcdf engine); return the path.

    ``arviz.from_emcee`` converts the sampler (``posterior``: one variable per name, dims
    ``(chain, draw)`` with the walkers as chains; ``sample_stats``: ``lp``); the first ``discard``
    steps are dropped and every ``thin``-th step kept (``draw`` keeps the step index). With
    ``transform`` ((S, n) theta -> (S, n) values, as for :func:`summarize_chain`) the posterior
    variables hold the transformed (physical) values. ``attrs`` go to the posterior group's
    attributes, with ``burn_in``, ``thin`` and ``parameter_space``. Works with ArviZ 0.x
    (InferenceData) and 1.x (xarray DataTree).
    """
    with warnings.catch_warnings():   # ArviZ 0.x announces its 1.x refactor on import
        warnings.simplefilter("ignore", FutureWarning)
        import arviz as az

    ndim = sampler.ndim
    names = [str(n) for n in names] if names is not None else [f"theta{i}" for i in range(ndim)]
    if len(names) != ndim:
        raise ValueError(f"{len(names)} names for {ndim} parameters")
    discard, thin = int(discard), max(int(thin), 1)
    data = az.from_emcee(sampler, var_names=names)
    data = data.isel(draw=slice(discard, None, thin))
    post = data["posterior"]
    if transform is not None:
        chain = sampler.get_chain(discard=discard, thin=thin)          # (S, W, n)
        s, w, n = chain.shape
        vals = np.asarray(transform(chain.reshape(s * w, n)), dtype=np.float64).reshape(s, w, n)
        for i, name in enumerate(names):
            da = post[name]
            by_dim = {"draw": 0, "chain": 1}
            arr = np.transpose(vals[:, :, i], [by_dim[d] for d in da.dims])
            post[name] = da.copy(data=arr)
    post.attrs.update({"burn_in": discard, "thin": thin,
                       "parameter_space": "physical values" if transform is not None else "sampler coordinates",
                       **(attrs or {})})
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.exists():
        path.unlink()
    data.to_netcdf(str(path), engine="h5netcdf")
    return path


def summarize_chain(sampler, *, discard: int | None = None, transform=None, names=None) -> dict:
    """Median and 16/84 % quantiles per parameter, acceptance fraction, autocorrelation time, warnings."""
    n_total = sampler.iteration
    if discard is None:
        discard = n_total // 4
    chain = sampler.get_chain(discard=discard, flat=True)
    values = np.asarray(transform(chain)) if transform is not None else chain
    ndim = values.shape[1]
    names = list(names) if names is not None else [f"theta{i}" for i in range(ndim)]
    tau = np.asarray(sampler.get_autocorr_time(tol=0, discard=discard), float)
    warnings = []
    n_used = n_total - discard
    if np.any(~np.isfinite(tau)) or n_used < MIN_TAU_MULTIPLE * np.nanmax(tau):
        warnings.append(f"the chain ({n_used} steps after {discard} burn-in) is shorter than {MIN_TAU_MULTIPLE} "
                        f"autocorrelation times (tau up to {np.nanmax(tau):.1f}); run more steps (resumable)")
    acc = float(np.mean(sampler.acceptance_fraction))
    if not 0.1 < acc < 0.9:
        warnings.append(f"mean acceptance fraction {acc:.2f} is unusual (0.2-0.5 is typical)")
    params = {}
    for i, n in enumerate(names):
        q16, q50, q84 = np.percentile(values[:, i], [16, 50, 84])
        params[n] = {"median": float(q50), "q16": float(q16), "q84": float(q84),
                     "mean": float(np.mean(values[:, i])), "std": float(np.std(values[:, i])),
                     "autocorr_time": float(tau[i])}
    return {"parameters": params, "acceptance_fraction": acc, "autocorr_time": tau.tolist(),
            "n_steps": int(n_total), "n_walkers": int(sampler.nwalkers), "discard": int(discard),
            "n_samples": int(values.shape[0]), "warnings": warnings}
