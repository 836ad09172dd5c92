"""Camera models: pixel coordinates <-> unit view directions in the world frame.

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

__all__ = [
    "PinholeCamera",
    "FisheyeEquidistantCamera",
    "KannalaBrandtCamera",
    "EquirectangularCamera",
    "rotation_from_yaw_pitch_roll",
    "camera_from_dict",
    "CAMERA_MODELS",
]

_NEWTON_STEPS = 12


def _float_array(value) -> Float[Array, "..."]:
    """``value`` as a floating JAX array (keeps a float dtype, else the default float)."""
    arr = jnp.asarray(value)
    if not jnp.issubdtype(arr.dtype, jnp.floating):
        arr = arr.astype(jnp.result_type(float))
    return arr


def _tiny(dtype) -> float:
    """A small positive threshold for guarded divisions in ``dtype``."""
    return float(jnp.finfo(dtype).eps) ** 2 * 16.0


def _safe_norm(vec: Float[Array, "... 3"]) -> Float[Array, "..."]:
    """Euclidean norm along the last axis, with a finite gradient at zero (double-where)."""
    sq = jnp.sum(vec * vec, axis=-1)
    is_zero = sq <= _tiny(vec.dtype)
    return jnp.where(is_zero, 0.0, jnp.sqrt(jnp.where(is_zero, 1.0, sq)))


def _normalize(vec: Float[Array, "... 3"]) -> Float[Array, "... 3"]:
    """Unit vectors along the last axis; a zero vector maps to +z (finite gradients)."""
    norm = _safe_norm(vec)
    is_zero = norm <= 0.0
    unit = vec / jnp.where(is_zero, 1.0, norm)[..., None]
    plus_z = jnp.zeros_like(vec).at[..., 2].set(1.0)
    return jnp.where(is_zero[..., None], plus_z, unit)


def _horizontal(azimuth_rad: Float[Array, ""]) -> Float[Array, "3"]:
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
        >>> R[2]                                               # axis = (1, 0, 0)
    """
    yaw, pitch, roll = (_float_array(a) for a in (yaw_deg, pitch_deg, roll_deg))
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


def _rotation_or_default(rotation, default_fn) -> Float[Array, "3 3"]:
    rot = default_fn() if rotation is None else _float_array(rotation)
    if rot.shape != (3, 3):
        raise ValueError(f"rotation must be a 3x3 matrix, got shape {rot.shape}")
    return rot


def _pixel_grid(width: int, height: int, dtype) -> tuple[Float[Array, "h w"], Float[Array, "h w"]]:
    """Pixel-centre coordinates (cols, rows), each (height, width)."""
    cols, rows = jnp.meshgrid(jnp.arange(width, dtype=dtype) + 0.5, jnp.arange(height, dtype=dtype) + 0.5)
    return cols, rows


def _in_image(cols, rows, width: int, height: int) -> Bool[Array, "..."]:
    return (cols >= 0.0) & (cols <= width) & (rows >= 0.0) & (rows <= height)


class _Camera(eqx.Module):
    """Shared API: ``directions``, ``pixel_directions``, ``project``, ``valid_mask``."""

    width: int = eqx.field(static=True)
    height: int = eqx.field(static=True)
    _sees_every_pixel = True  # class constant: False where valid_mask must be computed

    def _dtype(self):
        """The camera's float dtype: that of its array fields."""
        return jnp.result_type(*jax.tree_util.tree_leaves(self))

    def _camera_dirs(self, cols, rows) -> tuple[Float[Array, "... 3"], Bool[Array, "..."]]:
        raise NotImplementedError

    def _camera_pixels(self, cam_dirs) -> tuple[Float[Array, "..."], Float[Array, "..."], Bool[Array, "..."]]:
        raise NotImplementedError

    def _coerce_pixels(self, cols, rows):
        dtype = jnp.result_type(self._dtype(), _float_array(cols), _float_array(rows))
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
        return self.pixel_directions(*_pixel_grid(self.width, self.height, self._dtype()))

    def valid_mask(self) -> Bool[Array, "height width"]:
        """True for pixel centres that see the scene (all True for pinhole and panorama)."""
        if self._sees_every_pixel:
            return jnp.ones((self.height, self.width), bool)
        return self.pixel_valid(*_pixel_grid(self.width, self.height, self._dtype()))

    def project(
        self, world_dirs: Float[Array, "*shape 3"]
    ) -> tuple[Float[Array, "*shape"], Float[Array, "*shape"], Bool[Array, "*shape"]]:
        """Pixel coordinates (cols, rows) of world directions and a validity mask.

        ``valid`` is True where the direction is imaged inside the frame (and,
        for fisheyes, inside the field of view). Directions need not be unit
        length. Coordinates are finite everywhere, meaningless where invalid.
        """
        world_dirs = _float_array(world_dirs)
        return _project_jit(self, world_dirs.astype(jnp.result_type(self._dtype(), world_dirs)))


# Jitted kernels (one compile per camera type, image size, input shape and dtype).
@eqx.filter_jit
def _directions_jit(camera, cols, rows):
    cam_dirs, _ = camera._camera_dirs(cols, rows)
    return cam_dirs @ camera.rotation.astype(cols.dtype)  # = R.T @ d for each row vector


@eqx.filter_jit
def _valid_jit(camera, cols, rows):
    return camera._camera_dirs(cols, rows)[1]


@eqx.filter_jit
def _project_jit(camera, world_dirs):
    cam_dirs = _normalize(world_dirs @ camera.rotation.astype(world_dirs.dtype).T)
    cols, rows, ok = camera._camera_pixels(cam_dirs)
    return cols, rows, ok & _in_image(cols, rows, camera.width, camera.height)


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
        hfov = jnp.deg2rad(_float_array(hfov_deg))
        self.focal_px = (0.5 * self.width) / jnp.tan(0.5 * hfov)
        self.cx = _float_array(0.5 * self.width if cx is None else cx)
        self.cy = _float_array(0.5 * self.height if cy is None else cy)
        self.rotation = _rotation_or_default(
            rotation, lambda: rotation_from_yaw_pitch_roll(yaw_deg, pitch_deg, roll_deg))

    def _camera_dirs(self, cols, rows):
        x = (cols - self.cx.astype(cols.dtype)) / self.focal_px.astype(cols.dtype)
        y = (rows - self.cy.astype(cols.dtype)) / self.focal_px.astype(cols.dtype)
        cam = jnp.stack([x, y, jnp.ones_like(x)], axis=-1)
        return _normalize(cam), jnp.ones(x.shape, bool)

    def _camera_pixels(self, cam_dirs):
        z = cam_dirs[..., 2]
        in_front = z > _tiny(cam_dirs.dtype) ** 0.5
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
        self.fx, self.fy, self.cx, self.cy, self.k = (_float_array(v) for v in (fx, fy, cx, cy, k))
        if self.k.shape != (4,):
            raise ValueError(f"k must hold 4 coefficients (k1, k2, k3, k4), got shape {self.k.shape}")
        self.theta_max = jnp.deg2rad(_float_array(theta_max_deg))
        self.rotation = _rotation_or_default(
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
        td = _safe_norm(jnp.stack([mx, my, jnp.zeros_like(mx)], axis=-1))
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
        return _normalize(cam), valid

    def _camera_pixels(self, cam_dirs):
        x, y, z = cam_dirs[..., 0], cam_dirs[..., 1], cam_dirs[..., 2]
        sin_t = _safe_norm(jnp.stack([x, y, jnp.zeros_like(x)], axis=-1))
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
        >>> cam.pixel_directions(128.0, 128.0)   # the zenith, (0, 0, 1)
    """

    def __init__(self, width, height, cx, cy, radius_px, fov_deg=180.0, north_deg=0.0,
                 east="left", *, rotation=None):
        if east not in ("left", "right"):
            raise ValueError(f"east must be 'left' or 'right', got {east!r}")
        half_fov = 0.5 * jnp.deg2rad(_float_array(fov_deg))
        focal = _float_array(radius_px) / half_fov
        if rotation is None:
            north = jnp.deg2rad(_float_array(north_deg))
            sign = 1.0 if east == "left" else -1.0
            # image-up has azimuth sign*north; image-right sign*(north - 90 deg).
            image_up = _horizontal(sign * north)
            image_right = _horizontal(sign * (north - 0.5 * jnp.pi))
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
        >>> pano.directions()[0, 0]     # near the zenith
    """

    rotation: Float[Array, "3 3"]

    def __init__(self, width, height, yaw_deg=0.0, *, rotation=None):
        self.width = int(width)
        self.height = int(height)

        def from_yaw():
            centre = jnp.deg2rad(_float_array(yaw_deg)) + jnp.pi
            forward = _horizontal(centre)
            right = _horizontal(centre + 0.5 * jnp.pi)
            down = jnp.zeros_like(forward).at[2].set(-1.0)
            return jnp.stack([right, down, forward])

        self.rotation = _rotation_or_default(rotation, from_yaw)

    def _camera_dirs(self, cols, rows):
        lon = (cols / self.width - 0.5) * (2.0 * jnp.pi)
        lat = (0.5 - rows / self.height) * jnp.pi
        cam = jnp.stack([jnp.cos(lat) * jnp.sin(lon), -jnp.sin(lat), jnp.cos(lat) * jnp.cos(lon)], axis=-1)
        return cam, jnp.ones(cols.shape, bool)

    def _camera_pixels(self, cam_dirs):
        x, y, z = cam_dirs[..., 0], cam_dirs[..., 1], cam_dirs[..., 2]
        horiz = _safe_norm(jnp.stack([x, z, jnp.zeros_like(x)], axis=-1))
        at_pole = horiz <= 0.0
        # atan2 has an infinite gradient at (0, 0): feed a safe point at the poles.
        lon = jnp.where(at_pole, 0.0, jnp.arctan2(jnp.where(at_pole, 0.0, x), jnp.where(at_pole, 1.0, z)))
        lat = jnp.arctan2(-y, jnp.where(at_pole, 0.0, horiz))
        cols = (lon / (2.0 * jnp.pi) + 0.5) * self.width
        rows = (0.5 - lat / jnp.pi) * self.height
        return cols, rows, jnp.ones(cols.shape, bool)


# ---------------------------------------------------------------------------
# Scene-file ``camera`` objects


_REQUIRED = object()


def _fail(field: str, problem: str, fix: str):
    raise ValueError(f"camera.{field}: {problem}; fix: {fix}")


def _number(d: dict, field: str, hint: str, default=_REQUIRED, ok=lambda v: True):
    """``d[field]`` as a float (``default`` if absent), checked by ``ok``; else a one-line ValueError."""
    value = d.get(field)
    if value is None:
        if default is _REQUIRED:
            _fail(field, f"missing (required for model {d.get('model')!r})", f'add "{field}": <{hint}>')
        return default
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value != value or abs(value) == float("inf"):
        _fail(field, f"must be a finite number, got {value!r}", f'give "{field}" as {hint}')
    if not ok(value):
        _fail(field, f"{value!r} is out of range", f'give "{field}" as {hint}')
    return float(value)


def _size(d: dict, field: str) -> int:
    value = _number(d, field, "pixels, a positive integer", ok=lambda v: v >= 1 and v == int(v))
    return int(value)


def _rotation_field(d: dict):
    if d.get("rotation") is None:
        return None
    fix = 'give "rotation" as 3 rows of 3 numbers mapping world (x east, y north, z up) to camera axes'
    try:
        rot = [[float(v) for v in row] for row in d["rotation"]]
    except (TypeError, ValueError):
        _fail("rotation", "must be a 3x3 matrix of numbers", fix)
    if len(rot) != 3 or any(len(row) != 3 for row in rot):
        _fail("rotation", "must be a 3x3 matrix (3 rows of 3 numbers)", fix)
    arr = jnp.asarray(rot, jnp.result_type(float))
    if not bool(jnp.allclose(arr @ arr.T, jnp.eye(3), atol=1e-4)):
        _fail("rotation", "is not orthonormal (R @ R.T != I)", fix)
    return arr


_DEG_AZIMUTH = "degrees clockwise from north"
_DEG_PITCH = ("degrees above the horizon, -90 to 90", lambda v: -90.0 <= v <= 90.0)
_POSITIVE = lambda v: v > 0  # noqa: E731


def _pinhole(d):
    return PinholeCamera(
        _size(d, "width"), _size(d, "height"),
        _number(d, "hfov_deg", "degrees, between 0 and 180", ok=lambda v: 0.0 < v < 180.0),
        _number(d, "yaw_deg", _DEG_AZIMUTH, 0.0),
        _number(d, "pitch_deg", _DEG_PITCH[0], 0.0, _DEG_PITCH[1]),
        _number(d, "roll_deg", "degrees", 0.0),
        cx=_number(d, "cx", "pixels", None), cy=_number(d, "cy", "pixels", None),
        rotation=_rotation_field(d))


def _fisheye_equidistant(d):
    east = d.get("east", "left")
    if east not in ("left", "right"):
        _fail("east", f'must be "left" or "right", got {east!r}',
              'use "left" for a normal all-sky image seen from below, "right" for a mirrored one')
    return FisheyeEquidistantCamera(
        _size(d, "width"), _size(d, "height"), _number(d, "cx", "pixels"), _number(d, "cy", "pixels"),
        _number(d, "radius_px", "pixels, positive", ok=_POSITIVE),
        fov_deg=_number(d, "fov_deg", "degrees, between 0 and 360", 180.0, lambda v: 0.0 < v <= 360.0),
        north_deg=_number(d, "north_deg", "degrees clockwise from image-up", 0.0),
        east=east, rotation=_rotation_field(d))


def _kannala_brandt(d):
    k = d.get("k", [0.0, 0.0, 0.0, 0.0])
    if (not isinstance(k, (list, tuple)) or len(k) != 4
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in k)):
        _fail("k", f"must be a list of 4 numbers [k1, k2, k3, k4], got {k!r}", 'give "k": [k1, k2, k3, k4]')
    return KannalaBrandtCamera(
        _size(d, "width"), _size(d, "height"),
        _number(d, "fx", "pixels, positive", ok=_POSITIVE), _number(d, "fy", "pixels, positive", ok=_POSITIVE),
        _number(d, "cx", "pixels"), _number(d, "cy", "pixels"), k=[float(v) for v in k],
        yaw_deg=_number(d, "yaw_deg", _DEG_AZIMUTH, 180.0),
        pitch_deg=_number(d, "pitch_deg", _DEG_PITCH[0], 90.0, _DEG_PITCH[1]),
        roll_deg=_number(d, "roll_deg", "degrees", 0.0), rotation=_rotation_field(d))


def _equirectangular(d):
    return EquirectangularCamera(_size(d, "width"), _size(d, "height"), _number(d, "yaw_deg", _DEG_AZIMUTH, 0.0),
                                 rotation=_rotation_field(d))


CAMERA_MODELS = {
    "pinhole": _pinhole,
    "fisheye-equidistant": _fisheye_equidistant,
    "fisheye-kannala-brandt": _kannala_brandt,
    "equirectangular": _equirectangular,
}


def camera_from_dict(d: dict):
    """A camera from a scene file's ``camera`` object (``scene-format.md``).

    Unknown extra fields are ignored (the format may grow). Any problem raises
    ``ValueError`` with one line naming the field and how to fix it.

    Example:
        >>> camera_from_dict({"model": "pinhole", "width": 320, "height": 240,
        ...                   "hfov_deg": 60.0, "yaw_deg": 175.0, "pitch_deg": 25.0})
    """
    if not isinstance(d, dict):
        raise ValueError(f"camera: must be a JSON object, got {type(d).__name__}; "
                         f'fix: give "camera": {{"model": ..., "width": ..., "height": ...}}')
    names = ", ".join(CAMERA_MODELS)
    model = d.get("model")
    if model is None:
        _fail("model", "missing", f'add "model": one of {names}')
    if model not in CAMERA_MODELS:
        _fail("model", f"unknown model {model!r}", f"use one of {names}")
    return CAMERA_MODELS[model](d)
