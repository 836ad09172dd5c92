"""fitting: inverse estimation for atmos_jax (public face)."""
