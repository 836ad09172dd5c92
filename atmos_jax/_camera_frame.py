"""The camera frame: world <-> camera rotations and the vector and pixel-grid helpers of the camera models.

World frame at the observer: x east, y north, z up; camera frame: x
image-right, y image-down, z along the optical axis (``camera_dir = rotation @
world_dir``). Angles in degrees at the public face, pixels as continuous floats.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

from ._numerics import float_array

__all__ = [
    "rotation_from_yaw_pitch_roll",
    "rotation_or_default",
    "guard_tiny",
    "safe_norm",
    "normalize",
    "horizontal_unit",
    "pixel_grid",
    "in_image",
]


def guard_tiny(dtype) -> float:
    """A small positive threshold for guarded divisions in ``dtype`` (16 eps^2, dimensionless)."""
    return float(jnp.finfo(dtype).eps) ** 2 * 16.0


def safe_norm(vec: Float[Array, "... 3"]) -> Float[Array, "..."]:
    """Euclidean norm along the last axis, with a finite gradient at zero (double-where).

    The squares are summed component by component: ``jnp.sum`` over a last axis of 3 became a library
    reduction on CPU that XLA could not fuse with the rays' other arithmetic."""
    x, y, z = vec[..., 0], vec[..., 1], vec[..., 2]
    sq = x * x + y * y + z * z
    is_zero = sq <= guard_tiny(vec.dtype)
    return jnp.where(is_zero, 0.0, jnp.sqrt(jnp.where(is_zero, 1.0, sq)))


def normalize(vec: Float[Array, "... 3"]) -> Float[Array, "... 3"]:
    """Unit vectors along the last axis; a zero vector maps to +z (finite gradients)."""
    norm = safe_norm(vec)
    is_zero = norm <= 0.0
    safe = jnp.where(is_zero, 1.0, norm)
    # component by component (a (..., 3) select against a +z array was a constant of the frame's size)
    return jnp.stack([jnp.where(is_zero, 0.0, vec[..., 0] / safe), jnp.where(is_zero, 0.0, vec[..., 1] / safe),
                      jnp.where(is_zero, 1.0, vec[..., 2] / safe)], axis=-1)


def horizontal_unit(azimuth_rad: Float[Array, ""]) -> Float[Array, "3"]:
    """Unit horizontal world vector at an azimuth (radians clockwise from north)."""
    return jnp.stack([jnp.sin(azimuth_rad), jnp.cos(azimuth_rad), jnp.zeros_like(azimuth_rad)])


def rotation_from_yaw_pitch_roll(yaw_deg, pitch_deg, roll_deg=0.0) -> Float[Array, "3 3"]:
    """World-to-camera rotation for a camera aimed by yaw, pitch and roll.

    Args:
        yaw_deg: azimuth of the optical axis, degrees clockwise from north.
        pitch_deg: elevation of the optical axis above the horizon, degrees.
        roll_deg: rotation about the optical axis, degrees; positive turns the
            camera (and so the image frame) clockwise as seen from behind the
            camera, like an aircraft banking right: the horizon then appears
            tilted counter-clockwise in the image.

    Returns:
        (3, 3) matrix whose rows are the camera x (image-right), y (image-down)
        and z (optical axis) axes in world coordinates.

    Example:
        >>> R = rotation_from_yaw_pitch_roll(90.0, 0.0, 0.0)   # looking east
        >>> [round(float(x), 6) + 0.0 for x in R[2]]           # axis = (1, 0, 0)
        [1.0, 0.0, 0.0]
    """
    yaw, pitch, roll = (float_array(a) for a in (yaw_deg, pitch_deg, roll_deg))
    dtype = jnp.result_type(yaw, pitch, roll)
    return _rotation_jit(yaw.astype(dtype), pitch.astype(dtype), roll.astype(dtype))


@jax.jit
def _rotation_jit(yaw_deg, pitch_deg, roll_deg):
    yaw, pitch, roll = jnp.deg2rad(yaw_deg), jnp.deg2rad(pitch_deg), jnp.deg2rad(roll_deg)
    zero = jnp.zeros_like(yaw)
    forward = jnp.stack([jnp.sin(yaw) * jnp.cos(pitch), jnp.cos(yaw) * jnp.cos(pitch), jnp.sin(pitch)])
    right0 = jnp.stack([jnp.cos(yaw), -jnp.sin(yaw), zero])
    up0 = jnp.stack([-jnp.sin(yaw) * jnp.sin(pitch), -jnp.cos(yaw) * jnp.sin(pitch), jnp.cos(pitch)])
    right = jnp.cos(roll) * right0 - jnp.sin(roll) * up0
    up = jnp.cos(roll) * up0 + jnp.sin(roll) * right0
    return jnp.stack([right, -up, forward])


def rotation_or_default(rotation, default_fn) -> Float[Array, "3 3"]:
    """``rotation`` as a checked (3, 3) float array, or ``default_fn()`` when it is None."""
    rot = default_fn() if rotation is None else float_array(rotation)
    if rot.shape != (3, 3):
        raise ValueError(f"rotation must be a 3x3 matrix, got shape {rot.shape}")
    return rot


def pixel_grid(width: int, height: int, dtype) -> tuple[Float[Array, "h w"], Float[Array, "h w"]]:
    """Pixel-centre coordinates (cols, rows), each (height, width)."""
    cols, rows = jnp.meshgrid(jnp.arange(width, dtype=dtype) + 0.5, jnp.arange(height, dtype=dtype) + 0.5)
    return cols, rows


def in_image(cols, rows, width: int, height: int) -> Bool[Array, "..."]:
    """True where continuous pixel coordinates (pixels) lie inside a ``width`` x ``height`` frame."""
    return (cols >= 0.0) & (cols <= width) & (rows >= 0.0) & (rows <= height)
