"""atmos_jax: differentiable daylight sky scattering (public face)."""
