"""Free parameters, their bounds and the smooth unbounded coordinates the solvers work in.

Each fittable parameter of :class:`atmos_jax.Params` (``atmos_jax.PARAMETER_NAMES`` =
``c, v, K, p_n, g``, plus ``aerosol_ssa`` and ``ground_albedo``) has a *coordinate* ``u`` and a hard box ``[lo, hi]`` on it.
The fitting names ARE the ``Params`` field names; only the user-facing spelling ``ssa``
(``--free c,v,ssa``, ``fixed={"ssa": 0.9}``) is accepted as an alias of ``aerosol_ssa``
(:func:`canonical_name`). Three forms of c appear, each under its own name: ``c`` (physical,
the ``Params`` field), ``c_scaled = c / C_UNIT`` (well-scaled covariance units) and the solver
coordinate ``log_aod550``:

* ``c``: ``u = log(AOD(550 nm))``, the *extinction* aerosol optical depth that
  ``c`` gives at the current ``v``, ``K`` and ``ssa``
  (``atmos_jax.aerosol_optical_depth`` = ``beta_M H_M / ssa``), box
  AOD 0.001 ... 3. ``c`` itself stays the scattering coefficient (sky brightness
  ~ ssa x AOD), so at a fixed coordinate ``c = AOD(550) * ssa / aod_per_unit_c(v, K)``:
  with ssa = 1 (the default) nothing changes. Eq. (12) with Smits' unit correction makes c's meaning
  depend steeply on v (at v = 3.3 the same AOD needs ~300x the c of v = 4), so
  c itself is hopelessly correlated with v; log AOD(550) is well scaled and
  nearly orthogonal to v. At v = 4 the box is c ~ 7e-19 ... 2e-15 (the seed's
  6e-17 ... 25e-17, T ~ 1.9 ... 4.8, is only the typical range, not a prior);
* ``v``: 2 ... 5 (Angstrom exponent 0 ... 3);
* ``K``: 0.656 ... 0.69 (the seed's range, Preetham's K at 400 ... 800 nm);
* ``p_n``: 0 ... 0.1 (far below the King-factor pole at 6/7);
* ``g``: 0 ... 0.95 (Henyey-Greenstein asymmetry, forward scattering);
* ``aerosol_ssa``: 0.5 ... 1.0 (aerosol single-scattering albedo; default fixed at 1 = no absorption);
* ``ground_albedo``: 0 ... 0.9 (Lambertian ground albedo, alias ``albedo``; default fixed at the
  scene's ``ground_albedo`` or 0; it acts only through multiple scattering).

The solver's unbounded variable ``theta`` maps onto the box by a scaled
logistic, ``u = lo + (hi - lo) * sigmoid(theta)``. The MCMC prior is uniform
in ``u`` (log-uniform in AOD(550)) inside the box; its density in ``theta``
carries the logistic's Jacobian (:meth:`FreeParameters.log_prior`).

Example:
    >>> fp = FreeParameters.from_names(["c", "v"])
    >>> theta = fp.theta_from_values({"c": 1.3e-16, "v": 4.0, "K": 0.6777})
    >>> {k: float(f"{float(x):.6g}") for k, x in fp.values(theta, {"K": 0.6777}).items()}
    {'c': 1.3e-16, 'v': 4.0}
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._errors import InputError

__all__ = ["BOUNDS", "C_UNIT", "TYPICAL_C_RANGE", "FreeParameters", "parse_free", "DEFAULT_FIXED", "aod_per_unit_c",
           "canonical_name", "canonical_values", "PARAMETER_ORDER", "ALIASES", "coordinate_name"]

#: the fittable ``atmos_jax.Params`` fields: ``atmos_jax.PARAMETER_NAMES`` + ``aerosol_ssa``, ``ground_albedo``
#: (checked by a test)
PARAMETER_ORDER = ("c", "v", "K", "p_n", "g", "aerosol_ssa", "ground_albedo")
#: user-facing spellings accepted on input (``--free``, ``--ssa``, ``fixed=``) -> the one internal name
ALIASES = {"ssa": "aerosol_ssa", "albedo": "ground_albedo"}
#: ``c_scaled = c / C_UNIT``: the units of c in covariances and scaled value vectors
C_UNIT = 1e-17
#: hard boxes in physical units
BOUNDS = {"aod550": (1e-3, 3.0), "v": (2.0, 5.0), "K": (0.656, 0.69), "p_n": (0.0, 0.1), "g": (0.0, 0.95),
          "aerosol_ssa": (0.5, 1.0), "ground_albedo": (0.0, 0.9)}
#: the seed's range for c (documentation / multi-start seeds, not a prior)
TYPICAL_C_RANGE = (6e-17, 25e-17)
#: values used for fixed parameters unless the caller gives others
DEFAULT_FIXED = {"c": 1.3086e-16, "v": 4.0, "K": 0.6777, "p_n": 0.0279, "g": 0.76, "aerosol_ssa": 1.0,
                 "ground_albedo": 0.0}
#: a typical starting point (turbidity 3, v 3.5)
DEFAULT_START = {"aod550": 0.15, "v": 3.5, "K": 0.6777, "p_n": 0.0279, "g": 0.7, "aerosol_ssa": 0.9,
                 "ground_albedo": 0.1}
TYPICAL_AOD_RANGE = (0.05, 0.5)
UNITS = {"c": "Preetham/seed c (cm-based, see atmos_jax.mie_coefficient)", "v": "1", "K": "1", "p_n": "1", "g": "1", "aerosol_ssa": "1",
         "ground_albedo": "1"}


def canonical_name(name: str) -> str:
    """The internal parameter name of a user-facing spelling (``ssa`` -> ``aerosol_ssa``)."""
    return ALIASES.get(name, name)


def canonical_values(values: dict | None) -> dict:
    """{name: value} with aliases resolved (``{"ssa": 0.9}`` -> ``{"aerosol_ssa": 0.9}``)."""
    return {canonical_name(k): v for k, v in (values or {}).items()}


def coordinate_name(name: str) -> str:
    """The solver coordinate of a parameter: ``log_aod550`` stands for c, the others are their own."""
    return "log_aod550" if name == "c" else name


def parse_free(names) -> tuple[str, ...]:
    """Validate a free-parameter list (``"c,v"`` or a sequence) into canonical order.

    Raises:
        InputError: unknown or repeated names, or an empty list.

    Example:
        >>> parse_free("v, c")
        ('c', 'v')
    """
    if isinstance(names, str):
        names = [n.strip() for n in names.split(",") if n.strip()]
    names = [canonical_name(n) for n in names]
    valid = ", ".join(PARAMETER_ORDER) + " (ssa = aerosol_ssa, albedo = ground_albedo)"
    if not names:
        raise InputError("no free parameter given", f"name at least one of {valid}")
    for n in names:
        if n not in PARAMETER_ORDER:
            raise InputError(f"unknown parameter name {n!r}", f"free parameters are any of {valid} (comma-separated)")
    if len(set(names)) != len(names):
        raise InputError(f"a free parameter is repeated in {','.join(names)}", "name each parameter once")
    return tuple(n for n in PARAMETER_ORDER if n in names)


def aod_per_unit_c(v, K, aerosol_ssa=1.0):
    """Extinction AOD(550 nm) per unit c at Junge exponent v, Mie factor K and ssa (default scale height)."""
    import atmos_jax

    return atmos_jax.aerosol_optical_depth(atmos_jax.Params(c=1.0, v=v, K=K, aerosol_ssa=aerosol_ssa), 550e-9)


def _box(name: str) -> tuple[float, float]:
    if name == "c":
        lo, hi = BOUNDS["aod550"]
        return math.log(lo), math.log(hi)
    return BOUNDS[name]


@dataclasses.dataclass(frozen=True)
class FreeParameters:
    """Which parameters are free (static, hashable) and how theta maps to them.

    Attributes:
        names: free names in canonical order (subset of ``c, v, K, p_n, g, aerosol_ssa``).
        lower, upper: boxes on the coordinates ``u`` (``log_aod550`` for ``c``).

    Example:
        >>> FreeParameters.from_names("c,v").names
        ('c', 'v')
    """

    names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]

    @classmethod
    def from_names(cls, names) -> "FreeParameters":
        names = parse_free(names)
        boxes = [_box(n) for n in names]
        return cls(names, tuple(b[0] for b in boxes), tuple(b[1] for b in boxes))

    @property
    def size(self) -> int:
        return len(self.names)

    def coordinates(self, theta: Float[Array, " n"]) -> Float[Array, " n"]:
        """Box coordinates ``u = lo + (hi - lo) sigmoid(theta)``."""
        lo, hi = jnp.asarray(self.lower), jnp.asarray(self.upper)
        return lo + (hi - lo) * jax.nn.sigmoid(theta)

    def values(self, theta: Float[Array, " n"], fixed: dict | None = None) -> dict:
        """Physical values {name: scalar} (c in its physical units); ``fixed`` gives v, K, ssa when not free."""
        u = self.coordinates(theta)
        out = {n: u[i] for i, n in enumerate(self.names) if n != "c"}
        if "c" in self.names:
            ref = dict(DEFAULT_FIXED, **canonical_values(fixed))
            v = out.get("v", ref["v"])
            k = out.get("K", ref["K"])
            ssa = out.get("aerosol_ssa", ref["aerosol_ssa"])
            log_aod550 = u[self.names.index("c")]
            out["c"] = jnp.exp(log_aod550) / aod_per_unit_c(v, k, ssa)
        return {n: out[n] for n in self.names}

    def scaled_values(self, theta: Float[Array, " n"], fixed: dict | None = None) -> Float[Array, " n"]:
        """Physical values as a vector in ``names`` order, c as ``c_scaled = c / C_UNIT`` (well scaled)."""
        vals = self.values(theta, fixed)
        return jnp.stack([vals[n] / (C_UNIT if n == "c" else 1.0) for n in self.names])

    def theta_from_values(self, values: dict) -> Float[Array, " n"]:
        """Inverse map (values: c or extinction aod550, and v, K, ssa as needed); clipped 1e-9 of the box inside."""
        values = canonical_values(values)
        ref = dict(DEFAULT_FIXED, **values)
        out = []
        for n, lo, hi in zip(self.names, self.lower, self.upper):
            if n == "c":
                aod = values.get("aod550")
                if aod is None:
                    aod = float(ref["c"]) * float(aod_per_unit_c(float(ref["v"]), float(ref["K"]),
                                                                 float(ref["aerosol_ssa"])))
                u = math.log(max(float(aod), 1e-300))  # log_aod550
            else:
                u = float(values[n])
            f = min(max((u - lo) / (hi - lo), 1e-9), 1.0 - 1e-9)
            out.append(math.log(f / (1.0 - f)))
        return jnp.asarray(out, dtype=jnp.result_type(float))

    def log_prior(self, theta: Float[Array, " n"]) -> Float[Array, ""]:
        """log density in theta of a prior uniform in u over the box (log Jacobian of the logistic)."""
        return jnp.sum(jax.nn.log_sigmoid(theta) + jax.nn.log_sigmoid(-theta))

    def at_bound(self, theta, fraction: float = 1e-3) -> list[str]:
        """Names whose coordinate lies within ``fraction`` of the box width of a bound."""
        s = np.asarray(jax.nn.sigmoid(jnp.asarray(theta)))
        return [n for n, x in zip(self.names, s) if x < fraction or x > 1.0 - fraction]

    def random_starts(self, n: int, seed: int = 0) -> np.ndarray:
        """``n`` starting thetas drawn in the central part of each box (AOD(550) log-uniform 0.05 ... 0.5)."""
        rng = np.random.default_rng(seed)
        starts = []
        for _ in range(n):
            vals = {}
            for name in self.names:
                if name == "c":
                    lo, hi = np.log(TYPICAL_AOD_RANGE)
                    vals["aod550"] = float(np.exp(rng.uniform(lo, hi)))
                else:
                    lo, hi = BOUNDS[name]
                    vals[name] = float(rng.uniform(lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo)))
            starts.append(np.asarray(self.theta_from_values(vals)))
        return np.stack(starts) if starts else np.zeros((0, self.size))
