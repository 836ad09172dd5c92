"""Uncertainties and plain-language diagnostics at a least-squares optimum.

Covariance: Gauss-Newton ``(J^T J)^-1`` of the whitened (robust-transformed,
exposure-profiled) residuals, with J taken with respect to the physical
parameters in well-scaled units (``c_scaled = c / C_UNIT``). When the noise level is not
calibrated (photos, spectra without a sigma column) it is multiplied by the
reduced chi-square ``2 cost / (M - n)``; ``covariance_scaled`` says which.
Profiling the exposure in closed form makes J the variable-projection
Jacobian, whose ``(J^T J)^-1`` equals the marginal block of the joint
(parameters + exposure) Gauss-Newton covariance.

Derived quantities (delta method through ``jax.jacfwd``): the Angstrom exponent
alpha(440/870) of the fitted AODs (``angstrom_exponent``, AERONET's definition; also under its
older name ``angstrom_exponent_440_870``), the Junge law's nominal ``v - 2`` under its own name
``junge_v_minus_2``, AOD at 440, 550 and 870 nm, Preetham turbidity and the Rayleigh optical depth at 550 nm. The
AODs are *extinction* optical depths (``atmos_jax.aerosol_optical_depth``,
scattering / ssa: what a sun photometer measures); ``scattering_aod_440`` =
ssa x AOD(440) is what sky radiance alone constrains best. With ssa fixed at 1
(the default) the two are equal.

Example:
    >>> d = diagnose(args, theta, cost=12.0)     # doctest: +SKIP
    >>> d.std, d.warnings                        # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import itertools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import atmos_jax

from ._dense_jacobian import value_and_jacobian
from ._least_squares import FitArgs, aod_residuals, predicted_radiance, profiled_exposure, robust_transform
from ._parameters import C_UNIT, coordinate_name

__all__ = ["Diagnostics", "diagnose", "linearize", "derived_quantities", "AOD_WAVELENGTHS_NM", "DERIVED_NAMES",
           "coordinate_words"]

AOD_WAVELENGTHS_NM = (440, 550, 870)
DERIVED_NAMES = ("angstrom_exponent", "angstrom_exponent_440_870", "aod_440", "aod_550", "aod_870",
                 "turbidity", "rayleigh_optical_depth_550nm", "scattering_aod_440", "junge_v_minus_2")
CONDITION_LIMIT = 1e6
CORRELATION_LIMIT = 0.95


@dataclasses.dataclass
class Diagnostics:
    """Uncertainty summary of one fit (physical units; c in its physical units).

    values, std: {name: float} of the free parameters; covariance, correlation
    (n, n) of the physical parameters; coordinate_correlation (n, n) of the solver coordinates
    (``log_aod550`` for c); singular_values of the weighted Jacobian w.r.t. those coordinates;
    condition_number; reduced_chi2; dof; covariance_scaled (bool); exposure
    (per channel) and exposure_std; derived {name: (value, std)}; warnings;
    fitted (N, C) model values with the exposure applied (data units).
    """

    names: tuple
    values: dict
    std: dict
    covariance: np.ndarray
    correlation: np.ndarray
    singular_values: np.ndarray
    condition_number: float
    reduced_chi2: float
    dof: int
    covariance_scaled: bool
    exposure: np.ndarray
    exposure_std: np.ndarray | None
    derived: dict
    warnings: list
    fitted: np.ndarray | None = None
    coordinate_correlation: np.ndarray | None = None


def _full_values(scaled_free: jnp.ndarray, args: FitArgs) -> dict:
    """Physical {name: value} of every parameter from the free ones' scaled vector (``c_scaled`` for c)."""
    vals = args.fixed_dict()
    for i, n in enumerate(args.free.names):
        vals[n] = scaled_free[i] * (C_UNIT if n == "c" else 1.0)
    return vals


def coordinate_words(name: str) -> str:
    """The solver coordinate of a parameter in words for warnings (``log AOD(550)`` stands for c)."""
    return "log AOD(550) (i.e. c)" if coordinate_name(name) == "log_aod550" else name


def derived_quantities(values: dict, base_params=None) -> jnp.ndarray:
    """Vector of ``DERIVED_NAMES`` for physical {c, v, K, p_n, g, aerosol_ssa} (others from ``base_params``)."""
    import atmos_jax

    p = (base_params or atmos_jax.Params()).replace(**values)
    aod = [atmos_jax.aerosol_optical_depth(p, w * 1e-9) for w in AOD_WAVELENGTHS_NM]  # extinction (1/ssa)
    alpha = atmos_jax.angstrom_exponent(p)  # alpha(440/870) of these AODs
    return jnp.stack([alpha, alpha, *aod, atmos_jax.turbidity(p), atmos_jax.rayleigh_optical_depth(p, 550e-9),
                      aod[0] * p.aerosol_ssa, atmos_jax.junge_angstrom_exponent(p)])


def _correlation(cov: np.ndarray) -> np.ndarray:
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(divide="ignore", invalid="ignore"):
        corr = cov / np.outer(sd, sd)
    return np.where(np.isfinite(corr), corr, 0.0)


def _linearize_impl(theta, args: FitArgs):
    """Model values m (N, C) and the profiled exposure e (C,), with their derivatives (n, N, C) and (n, C)
    w.r.t. theta, in one forward pass (the exposure is ``_least_squares.profiled_exposure``: one implementation)."""
    def f(t, args):
        m = predicted_radiance(t, args)
        return m, profiled_exposure(m, args.obs)

    return value_and_jacobian(f, theta, args)


def _linearize_arrays(theta, args: FitArgs):
    (m, e), (dm, de) = _linearize_impl(theta, args)
    return m, e, dm, de


def linearize(theta, args: FitArgs):
    """``((m, e), (dm, de))`` of :func:`_linearize_impl`, compiled once per args structure (kept across
    processes when a compilation cache is set); the fit core reuses it for the reweighting."""
    m, e, dm, de = atmos_jax.persistent_call(_linearize_arrays, theta, args)
    return (m, e), (dm, de)
_robust_slope = eqx.filter_jit(lambda r, kind, k: jax.vmap(jax.grad(lambda x: robust_transform(x, kind, k)))(r))


def _residual_jacobians(theta, args: FitArgs):
    """(r (M,), J_profiled (M, n), J_joint (M, n+1) with a log-exposure column or None, exposure (C,), fitted)."""
    obs = args.obs
    (m, e), (dm, de) = linearize(theta, args)
    m, e, dm, de = (np.asarray(x) for x in (m, e, dm, de))
    y, sig, wt = (np.asarray(x) for x in (obs.observed, obs.sigma, obs.weight))
    n = dm.shape[0]
    a = np.sqrt(wt) / sig
    r = (a * (y - e[None, :] * m)).reshape(-1)
    jac = np.stack([(-a * (de[k][None, :] * m + e[None, :] * dm[k])).reshape(-1) for k in range(n)], axis=1)
    jac = jac.reshape(r.size, n)
    joint = None
    if obs.exposure == "global":
        cols = [(-a * e[None, :] * dm[k]).reshape(-1) for k in range(n)] + [(-a * e[None, :] * m).reshape(-1)]
        joint = np.stack(cols, axis=1)
    if obs.robust != "none":
        slope = np.asarray(_robust_slope(jnp.asarray(r), obs.robust, obs.robust_scale))
        jac = jac * slope[:, None]
        joint = None if joint is None else joint * slope[:, None]
    if obs.aod is not None:  # the direct-sun block: rows (tau_model - tau_measured) / sigma, no robust transform
        r_aod, j_aod = _aod_block(theta, args)
        r = np.concatenate([r, np.asarray(r_aod)])
        jac = np.concatenate([jac, np.asarray(j_aod)], axis=0)
        if joint is not None:  # the exposure column: the AOD does not depend on it
            joint = np.concatenate([joint, np.concatenate([np.asarray(j_aod), np.zeros((j_aod.shape[0], 1))], 1)])
    return r, jac, joint, e.copy(), e[None, :] * m


#: the direct-sun AOD block and its Jacobian w.r.t. theta: (K,), (K, n)
_aod_block = eqx.filter_jit(lambda theta, args: (aod_residuals(theta, args), jax.jacfwd(aod_residuals)(theta, args)))


def _scaled_values_jacobian(theta, args: FitArgs):
    """The free parameters' scaled values (c as c_scaled) and their derivative w.r.t. theta (one program)."""
    fixed = args.fixed_dict()

    def scaled(t):
        return args.free.scaled_values(t, fixed)

    return scaled(theta), jax.jacfwd(scaled)(theta)


def _derived_jacobian(scaled_free, args: FitArgs):
    """:func:`derived_quantities` at the scaled free values and its Jacobian (one program, not op by op)."""
    def derived(x):
        return derived_quantities(_full_values(x, args))

    return derived(scaled_free), jax.jacfwd(derived)(scaled_free)


def diagnose(args: FitArgs, theta, cost: float, *, sigma_calibrated: bool = False,
             status: str = "converged") -> Diagnostics:
    """Covariance, correlation, singular values, derived values and warnings at ``theta``."""
    free = args.free
    theta = jnp.asarray(theta)
    names = free.names
    n = len(names)
    _, j_theta, joint, exposure, fitted = _residual_jacobians(theta, args)
    vals_scaled, dvals = (np.asarray(x) for x in atmos_jax.persistent_call(_scaled_values_jacobian, theta, args))
    # the solver's box coordinates u (log_aod550 for c, the value itself otherwise): well conditioned
    sig = 1.0 / (1.0 + np.exp(-np.asarray(theta)))
    du_dtheta = (np.asarray(free.upper) - np.asarray(free.lower)) * sig * (1.0 - sig)
    j_u = j_theta / np.where(du_dtheta > 0, du_dtheta, 1e-300)[None, :]
    m = int(np.asarray(args.obs.weight).sum()) + (0 if args.obs.aod is None else int(args.obs.aod.shape[0]))
    n_exposure = {"fixed": 0, "global": 1}.get(args.obs.exposure, args.obs.observed.shape[1])
    dof = max(m - n - n_exposure, 1)
    chi2_red = 2.0 * float(cost) / dof
    scale2 = 1.0 if sigma_calibrated else chi2_red
    sv = np.linalg.svd(j_u, compute_uv=False) if j_u.size else np.zeros(0)
    cond = float(sv[0] / sv[-1]) if sv.size and sv[-1] > 0 else float("inf")
    cov_u = np.linalg.pinv(j_u.T @ j_u) * scale2
    cov_theta = np.linalg.pinv(j_theta.T @ j_theta) * scale2
    cov_scaled = dvals @ cov_theta @ dvals.T  # physical, c as c_scaled
    unit = np.array([C_UNIT if nm == "c" else 1.0 for nm in names])
    cov = cov_scaled * np.outer(unit, unit)
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    corr = _correlation(cov)
    corr_u = _correlation(cov_u)
    values = {nm: float(vals_scaled[i] * unit[i]) for i, nm in enumerate(names)}

    d_val, d_jac = (np.asarray(x) for x in atmos_jax.persistent_call(_derived_jacobian, jnp.asarray(vals_scaled), args))
    d_std = np.sqrt(np.clip(np.einsum("ij,jk,ik->i", d_jac, cov_scaled, d_jac), 0.0, None))
    derived = {k: (float(d_val[i]), float(d_std[i])) for i, k in enumerate(DERIVED_NAMES)}
    exposure_std = None
    if joint is not None:
        cov_joint = np.linalg.pinv(joint.T @ joint) * scale2
        exposure_std = exposure * float(np.sqrt(max(cov_joint[-1, -1], 0.0)))

    warnings = []
    if status != "converged":
        warnings.append(f"the solver did not converge ({status}); the estimates and errors are not reliable")
    if "c" in names and "K" in names:
        warnings.append("c and K are both free but enter the model only as the product c*K (eq. 12): the data "
                        "constrain c*K along a ridge, not c and K separately; K is held only by its prior box "
                        "0.656..0.69. Fix K (default 0.6777) to report c")
    if "p_n" in names and args.obs.exposure != "fixed":
        warnings.append("p_n is free but the photo is uncalibrated: p_n scales the Rayleigh brightness, which "
                        "the fitted exposure absorbs, so p_n is (nearly) degenerate with the exposure")
    if "aerosol_ssa" in names and args.obs.exposure != "fixed" and args.obs.aod is None:
        warnings.append("ssa is free but the data are uncalibrated: absorption dims the whole sky, which the "
                        "fitted exposure absorbs, so ssa is (nearly) degenerate with the exposure; fix ssa "
                        "(--ssa VALUE) unless the data are absolute")
    if "aerosol_ssa" in names and "c" in names and args.obs.aod is None:
        i, k = names.index("c"), names.index("aerosol_ssa")
        warnings.append(f"ssa and the AOD are both free: sky radiance constrains mainly ssa x AOD, so they are "
                        f"weakly separated (correlation of log AOD(550) and ssa {corr_u[i, k]:+.3f}; extinction "
                        f"AOD(440) {derived['aod_440'][0]:.3f} +- {derived['aod_440'][1]:.3f}, scattering AOD(440) "
                        f"{derived['scattering_aod_440'][0]:.3f} +- {derived['scattering_aod_440'][1]:.3f})")
    for nm in free.at_bound(theta):
        warnings.append(f"{nm} = {values[nm]:.4g} is at a bound of its box; the data push it outside, its std "
                        "is not meaningful (check the model, mask, or units)")
    if cond > CONDITION_LIMIT:
        weakest_direction = np.linalg.svd(j_u)[2][-1]
        weak = names[int(np.argmax(np.abs(weakest_direction)))]
        warnings.append(f"the weighted Jacobian is ill-conditioned (condition number {cond:.2g}); the data "
                        f"barely constrain a combination dominated by {weak}")
    for i, k in itertools.combinations(range(n), 2):
        if abs(corr_u[i, k]) > CORRELATION_LIMIT:
            a, b = (coordinate_words(x) for x in (names[i], names[k]))
            warnings.append(f"{a} and {b} are strongly correlated ({corr_u[i, k]:+.3f}): the data "
                            "cannot separate them well")
    # the reduced chi-square and residual-structure warnings: fitting._fit_quality (calibrated or not)
    if n == 0:
        warnings.append("no free parameter")
    return Diagnostics(names=names, values=values, std={nm: float(std[i]) for i, nm in enumerate(names)},
                       covariance=cov, correlation=corr, singular_values=sv, condition_number=cond,
                       reduced_chi2=chi2_red, dof=dof, covariance_scaled=not sigma_calibrated, exposure=exposure,
                       exposure_std=exposure_std, derived=derived, warnings=warnings,
                       fitted=fitted, coordinate_correlation=corr_u)
