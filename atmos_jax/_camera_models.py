"""The camera models: pixel coordinates <-> unit view directions in the world frame.

Conventions (``scene-format.md``):

- World frame at the observer: x east, y north, z up. Azimuth in degrees
  clockwise from north, zenith angle in degrees from straight up.
- Pixel ``(col, row)`` has its centre at ``(col + 0.5, row + 0.5)``; row 0 is
  the top of the image. Pixel coordinates are continuous floats in pixels.
- Every camera stores ``rotation``, a (3, 3) matrix mapping a world direction
  to the camera frame: x to image-right, y to image-down, z along the optical
  axis. ``camera_dir = rotation @ world_dir``; ``world_dir = rotation.T @ camera_dir``.

Every camera offers ``directions()`` (all pixel centres), ``pixel_directions``
(arbitrary pixel coordinates), ``project`` (directions -> pixel coordinates and
a validity mask) and ``valid_mask()``. Image sizes are static ints, so a jitted
function compiles once per camera model and image shape. Floating parameters
are arrays and follow the dtype they are given (Python floats become
``jnp.result_type(float)``: float32 unless x64 is enabled).

Scene-file ``camera`` objects become these cameras in ``atmos_jax._camera``;
rotations and the vector helpers live in ``atmos_jax._camera_frame``.

Example:
    >>> cam = PinholeCamera(64, 48, hfov_deg=60.0, yaw_deg=180.0, pitch_deg=20.0)
    >>> dirs = cam.directions()            # (48, 64, 3) unit world vectors
    >>> cols, rows, valid = cam.project(dirs)
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

from ._camera_frame import (
    guard_tiny,
    horizontal_unit,
    in_image,
    normalize,
    pixel_grid,
    rotation_from_yaw_pitch_roll,
    rotation_or_default,
    safe_norm,
)
from ._numerics import float_array

__all__ = [
    "PinholeCamera",
    "FisheyeEquidistantCamera",
    "KannalaBrandtCamera",
    "EquirectangularCamera",
]

_NEWTON_STEPS = 12


class _Camera(eqx.Module):
    """Shared API: ``directions``, ``pixel_directions``, ``project``, ``valid_mask``."""

    width: int = eqx.field(static=True)
    height: int = eqx.field(static=True)
    _sees_every_pixel = True  # class constant: False where valid_mask must be computed

    @property
    def dtype(self):
        """The camera's float dtype: that of its array fields."""
        return jnp.result_type(*jax.tree_util.tree_leaves(self))

    def _camera_dirs(self, cols, rows) -> tuple[Float[Array, "... 3"], Bool[Array, "..."]]:
        raise NotImplementedError

    def _camera_pixels(self, cam_dirs) -> tuple[Float[Array, "..."], Float[Array, "..."], Bool[Array, "..."]]:
        raise NotImplementedError

    def _coerce_pixels(self, cols, rows):
        dtype = jnp.result_type(self.dtype, float_array(cols), float_array(rows))
        return jnp.broadcast_arrays(jnp.asarray(cols, dtype), jnp.asarray(rows, dtype))

    def pixel_directions(
        self, cols: Float[Array, "*shape"], rows: Float[Array, "*shape"]
    ) -> Float[Array, "*shape 3"]:
        """Unit world directions at continuous pixel coordinates (pixels; centre of (0, 0) is (0.5, 0.5))."""
        return _directions_jit(self, *self._coerce_pixels(cols, rows))

    def pixel_valid(self, cols: Float[Array, "*shape"], rows: Float[Array, "*shape"]) -> Bool[Array, "*shape"]:
        """True where pixel coordinates see the scene (e.g. inside a fisheye image circle)."""
        return _valid_jit(self, *self._coerce_pixels(cols, rows))

    def directions(self) -> Float[Array, "height width 3"]:
        """Unit world directions (x east, y north, z up) of every pixel centre."""
        return self.pixel_directions(*pixel_grid(self.width, self.height, self.dtype))

    def valid_mask(self) -> Bool[Array, "height width"]:
        """True for pixel centres that see the scene (all True for pinhole and panorama)."""
        if self._sees_every_pixel:
            return jnp.ones((self.height, self.width), bool)
        return self.pixel_valid(*pixel_grid(self.width, self.height, self.dtype))

    def project(
        self, world_dirs: Float[Array, "*shape 3"]
    ) -> tuple[Float[Array, "*shape"], Float[Array, "*shape"], Bool[Array, "*shape"]]:
        """Pixel coordinates (cols, rows) of world directions and a validity mask.

        ``valid`` is True where the direction is imaged inside the frame (and,
        for fisheyes, inside the field of view). Directions need not be unit
        length. Coordinates are finite everywhere, meaningless where invalid.
        """
        world_dirs = float_array(world_dirs)
        return _project_jit(self, world_dirs.astype(jnp.result_type(self.dtype, world_dirs)))


# Jitted kernels (one compile per camera type, image size, input shape and dtype).
@eqx.filter_jit
def _directions_jit(camera, cols, rows):
    cam_dirs, _ = camera._camera_dirs(cols, rows)
    # R.T @ d for each row vector, as three sums of products: XLA on CPU hands a (P, 3) x (3, 3) dot to a
    # library call, and elementwise the sums fuse with the directions (a 512 x 512 fisheye's rays 13.6 ->
    # 10.6 ms, ad hoc)
    rot = camera.rotation.astype(cols.dtype)
    return jnp.stack([sum(cam_dirs[..., i] * rot[i, j] for i in range(3)) for j in range(3)], axis=-1)


@eqx.filter_jit
def _valid_jit(camera, cols, rows):
    return camera._camera_dirs(cols, rows)[1]


@eqx.filter_jit
def _project_jit(camera, world_dirs):
    cam_dirs = normalize(world_dirs @ camera.rotation.astype(world_dirs.dtype).T)
    cols, rows, ok = camera._camera_pixels(cam_dirs)
    return cols, rows, ok & in_image(cols, rows, camera.width, camera.height)


class PinholeCamera(_Camera):
    """Rectilinear (pinhole) camera; fields ``focal_px``, ``cx``, ``cy`` (pixels) and ``rotation``.

    Args:
        width, height: image size in pixels.
        hfov_deg: horizontal field of view, degrees (across ``width``).
        yaw_deg, pitch_deg, roll_deg: see :func:`rotation_from_yaw_pitch_roll`.
        cx, cy: principal point in pixels; default the image centre.
        rotation: (3, 3) world -> camera matrix, used instead of yaw/pitch/roll.

    Example:
        >>> cam = PinholeCamera(320, 240, hfov_deg=60.0, yaw_deg=175.0, pitch_deg=25.0)
        >>> cam.directions().shape
        (240, 320, 3)
    """

    focal_px: Float[Array, ""]
    cx: Float[Array, ""]
    cy: Float[Array, ""]
    rotation: Float[Array, "3 3"]

    def __init__(self, width, height, hfov_deg, yaw_deg=0.0, pitch_deg=0.0, roll_deg=0.0,
                 cx=None, cy=None, *, rotation=None):
        self.width = int(width)
        self.height = int(height)
        hfov = jnp.deg2rad(float_array(hfov_deg))
        self.focal_px = (0.5 * self.width) / jnp.tan(0.5 * hfov)
        self.cx = float_array(0.5 * self.width if cx is None else cx)
        self.cy = float_array(0.5 * self.height if cy is None else cy)
        self.rotation = rotation_or_default(
            rotation, lambda: rotation_from_yaw_pitch_roll(yaw_deg, pitch_deg, roll_deg))

    def _camera_dirs(self, cols, rows):
        x = (cols - self.cx.astype(cols.dtype)) / self.focal_px.astype(cols.dtype)
        y = (rows - self.cy.astype(cols.dtype)) / self.focal_px.astype(cols.dtype)
        cam = jnp.stack([x, y, jnp.ones_like(x)], axis=-1)
        return normalize(cam), jnp.ones(x.shape, bool)

    def _camera_pixels(self, cam_dirs):
        z = cam_dirs[..., 2]
        in_front = z > guard_tiny(cam_dirs.dtype) ** 0.5
        safe_z = jnp.where(in_front, z, 1.0)
        f = self.focal_px.astype(cam_dirs.dtype)
        cols = self.cx.astype(cam_dirs.dtype) + f * cam_dirs[..., 0] / safe_z
        rows = self.cy.astype(cam_dirs.dtype) + f * cam_dirs[..., 1] / safe_z
        return cols, rows, in_front


def _theta_over_sin(cos_t: Float[Array, "..."], sin_t: Float[Array, "..."]) -> Float[Array, "..."]:
    """theta / sin(theta) for theta = atan2(sin_t, cos_t) in [0, pi), finite at theta = 0 and theta -> pi."""
    theta = jnp.arctan2(sin_t, cos_t)
    small = theta < 1e-3
    big = sin_t < 1e-6  # backward-looking rays: ratio capped, the pixel is invalid anyway
    safe_sin = jnp.where(small | big, 1.0, sin_t)
    ratio = jnp.where(small, 1.0 + theta * theta / 6.0, theta / safe_sin)
    return jnp.where(big & ~small, theta / 1e-6, ratio)


class KannalaBrandtCamera(_Camera):
    """Calibrated fisheye with the Kannala-Brandt (OpenCV ``fisheye``) distortion.

    A camera-frame direction at angle ``theta`` (radians) from the optical axis
    and ``phi`` about it lands at ``(cx + fx*td*cos(phi), cy + fy*td*sin(phi))``
    with ``td = theta*(1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)``.
    Unprojection inverts ``td -> theta`` with ``newton_steps`` (static, default
    12) guarded Newton steps from ``theta = td`` (differentiable); pixels with
    no root in ``[0, theta_max]`` are marked invalid.

    Args:
        width, height: image size in pixels.
        fx, fy: focal lengths in pixels per radian of ``td``.
        cx, cy: principal point in pixels.
        k: distortion coefficients (k1, k2, k3, k4), dimensionless.
        yaw_deg, pitch_deg, roll_deg: aim of the optical axis; the default
            (180, 90, 0) looks straight up with north at image-up and east at
            image-left, like ``FisheyeEquidistantCamera``.
        rotation: (3, 3) world -> camera matrix instead of yaw/pitch/roll.
        theta_max_deg: largest off-axis angle imaged, degrees (default 180).

    Example:
        >>> cam = KannalaBrandtCamera(200, 200, 60.0, 60.0, 100.0, 100.0, k=(0.01, 0, 0, 0))
        >>> cam.valid_mask().shape
        (200, 200)
    """

    fx: Float[Array, ""]
    fy: Float[Array, ""]
    cx: Float[Array, ""]
    cy: Float[Array, ""]
    k: Float[Array, "4"]
    theta_max: Float[Array, ""]
    rotation: Float[Array, "3 3"]
    newton_steps: int = eqx.field(static=True)
    _sees_every_pixel = False

    def __init__(self, width, height, fx, fy, cx, cy, k=(0.0, 0.0, 0.0, 0.0), *,
                 yaw_deg=180.0, pitch_deg=90.0, roll_deg=0.0, rotation=None, theta_max_deg=180.0,
                 newton_steps=_NEWTON_STEPS):
        self.width = int(width)
        self.height = int(height)
        self.newton_steps = int(newton_steps)
        self.fx, self.fy, self.cx, self.cy, self.k = (float_array(v) for v in (fx, fy, cx, cy, k))
        if self.k.shape != (4,):
            raise ValueError(f"k must hold 4 coefficients (k1, k2, k3, k4), got shape {self.k.shape}")
        self.theta_max = jnp.deg2rad(float_array(theta_max_deg))
        self.rotation = rotation_or_default(
            rotation, lambda: rotation_from_yaw_pitch_roll(yaw_deg, pitch_deg, roll_deg))

    def _poly(self, theta):
        """td / theta = 1 + k1 t^2 + k2 t^4 + k3 t^6 + k4 t^8 and its derivative factor for Newton."""
        k1, k2, k3, k4 = (c.astype(theta.dtype) for c in self.k)
        t2 = theta * theta
        ratio = 1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)))
        d_td = 1.0 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + t2 * 9 * k4)))
        return ratio, d_td

    def _camera_dirs(self, cols, rows):
        dtype = cols.dtype
        mx = (cols - self.cx.astype(dtype)) / self.fx.astype(dtype)
        my = (rows - self.cy.astype(dtype)) / self.fy.astype(dtype)
        td = safe_norm(jnp.stack([mx, my, jnp.zeros_like(mx)], axis=-1))
        theta_max = self.theta_max.astype(dtype)
        theta = jnp.minimum(td, theta_max)

        def newton_step(_, theta):
            ratio, d_td = self._poly(theta)
            d_td = jnp.where(jnp.abs(d_td) < 1e-6, jnp.where(d_td < 0, -1e-6, 1e-6), d_td)
            return jnp.clip(theta - (theta * ratio - td) / d_td, 0.0, theta_max)

        theta = jax.lax.fori_loop(0, self.newton_steps, newton_step, theta)
        ratio, d_td = self._poly(theta)
        residual = jnp.abs(theta * ratio - td)
        valid = (residual <= 1e-4 * (1.0 + td)) & (d_td > 0.0)
        # sin(theta) / td = sinc(theta) / ratio at the root: no division by td near the axis.
        safe_ratio = jnp.where(jnp.abs(ratio) < 1e-6, 1.0, ratio)
        scale = jnp.sinc(theta / jnp.pi) / safe_ratio
        cam = jnp.stack([scale * mx, scale * my, jnp.cos(theta)], axis=-1)
        return normalize(cam), valid

    def _camera_pixels(self, cam_dirs):
        x, y, z = cam_dirs[..., 0], cam_dirs[..., 1], cam_dirs[..., 2]
        sin_t = safe_norm(jnp.stack([x, y, jnp.zeros_like(x)], axis=-1))
        theta = jnp.arctan2(sin_t, z)
        ratio, d_td = self._poly(theta)
        scale = ratio * _theta_over_sin(z, sin_t)  # td / sin(theta)
        cols = self.cx.astype(x.dtype) + self.fx.astype(x.dtype) * scale * x
        rows = self.cy.astype(x.dtype) + self.fy.astype(x.dtype) * scale * y
        valid = (theta <= self.theta_max.astype(x.dtype)) & (d_td > 0.0) & (theta < jnp.pi - 1e-6)
        return cols, rows, valid


class FisheyeEquidistantCamera(KannalaBrandtCamera):
    """All-sky equidistant fisheye looking up (radius proportional to zenith angle).

    Args:
        width, height: image size in pixels.
        cx, cy: image-circle centre (the zenith), pixels.
        radius_px: pixels from the centre to zenith angle ``fov_deg / 2``.
        fov_deg: full field of view, degrees (default 180: the whole sky).
        north_deg: image direction of north, degrees clockwise from image-up.
        east: ``"left"`` (a normal all-sky image, as seen from below) or
            ``"right"`` (a mirrored image).
        rotation: (3, 3) world -> camera matrix instead of north_deg/east
            (for a tilted camera); must put the optical axis along camera z.

    Pixels outside the image circle (zenith angle > fov/2) are invalid
    (``valid_mask``); their directions stay finite.

    Example:
        >>> cam = FisheyeEquidistantCamera(256, 256, 128.0, 128.0, 128.0)
        >>> cam.pixel_directions(128.0, 128.0).tolist()   # the zenith
        [0.0, 0.0, 1.0]
    """

    def __init__(self, width, height, cx, cy, radius_px, fov_deg=180.0, north_deg=0.0,
                 east="left", *, rotation=None):
        if east not in ("left", "right"):
            raise ValueError(f"east must be 'left' or 'right', got {east!r}")
        half_fov = 0.5 * jnp.deg2rad(float_array(fov_deg))
        focal = float_array(radius_px) / half_fov
        if rotation is None:
            north = jnp.deg2rad(float_array(north_deg))
            sign = 1.0 if east == "left" else -1.0
            # image-up has azimuth sign*north; image-right sign*(north - 90 deg).
            image_up = horizontal_unit(sign * north)
            image_right = horizontal_unit(sign * (north - 0.5 * jnp.pi))
            zenith = jnp.zeros_like(image_up).at[2].set(1.0)
            rotation = jnp.stack([image_right, -image_up, zenith])
        # Undistorted: td = theta exactly, so no Newton steps are needed.
        super().__init__(width, height, focal, focal, cx, cy, jnp.zeros(4, focal.dtype),
                         rotation=rotation, theta_max_deg=jnp.rad2deg(half_fov), newton_steps=0)

    @property
    def radius_px(self) -> Float[Array, ""]:
        """Pixels from the centre to the edge of the field of view."""
        return self.fx * self.theta_max


class EquirectangularCamera(_Camera):
    """Equirectangular panorama: columns are azimuth, rows are elevation.

    Column 0's left edge is azimuth ``yaw_deg``; azimuth grows to the right
    (clockwise from north) through 360 degrees. Rows run from elevation +90
    (top edge) to -90 (bottom edge). With ``rotation``, the image centre looks
    along camera z, image-right is camera x and image-up is camera -y.

    Args:
        width, height: image size in pixels (typically width = 2 * height).
        yaw_deg: azimuth of the left edge, degrees clockwise from north.
        rotation: (3, 3) world -> camera matrix instead of yaw.

    Example:
        >>> pano = EquirectangularCamera(512, 256, yaw_deg=0.0)
        >>> bool(pano.directions()[0, 0, 2] > 0.999)     # near the zenith
        True
    """

    rotation: Float[Array, "3 3"]

    def __init__(self, width, height, yaw_deg=0.0, *, rotation=None):
        self.width = int(width)
        self.height = int(height)

        def from_yaw():
            centre = jnp.deg2rad(float_array(yaw_deg)) + jnp.pi
            forward = horizontal_unit(centre)
            right = horizontal_unit(centre + 0.5 * jnp.pi)
            down = jnp.zeros_like(forward).at[2].set(-1.0)
            return jnp.stack([right, down, forward])

        self.rotation = rotation_or_default(rotation, from_yaw)

    def _camera_dirs(self, cols, rows):
        lon = (cols / self.width - 0.5) * (2.0 * jnp.pi)
        lat = (0.5 - rows / self.height) * jnp.pi
        cam = jnp.stack([jnp.cos(lat) * jnp.sin(lon), -jnp.sin(lat), jnp.cos(lat) * jnp.cos(lon)], axis=-1)
        return cam, jnp.ones(cols.shape, bool)

    def _camera_pixels(self, cam_dirs):
        x, y, z = cam_dirs[..., 0], cam_dirs[..., 1], cam_dirs[..., 2]
        horiz = safe_norm(jnp.stack([x, z, jnp.zeros_like(x)], axis=-1))
        at_pole = horiz <= 0.0
        # atan2 has an infinite gradient at (0, 0): feed a safe point at the poles.
        lon = jnp.where(at_pole, 0.0, jnp.arctan2(jnp.where(at_pole, 0.0, x), jnp.where(at_pole, 1.0, z)))
        lat = jnp.arctan2(-y, jnp.where(at_pole, 0.0, horiz))
        cols = (lon / (2.0 * jnp.pi) + 0.5) * self.width
        rows = (0.5 - lat / jnp.pi) * self.height
        return cols, rows, jnp.ones(cols.shape, bool)
