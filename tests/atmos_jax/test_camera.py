"""Camera models: round trips, known directions, rotations, edge gradients, dict parsing."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from atmos_jax import (
    EquirectangularCamera,
    FisheyeEquidistantCamera,
    KannalaBrandtCamera,
    PinholeCamera,
    camera_from_dict,
    rotation_from_yaw_pitch_roll,
)


def world_dir(zenith_deg, azimuth_deg):
    z, a = np.deg2rad(zenith_deg), np.deg2rad(azimuth_deg)
    return np.array([np.sin(z) * np.sin(a), np.sin(z) * np.cos(a), np.cos(z)])


CAMERAS = {
    "pinhole": lambda: PinholeCamera(40, 30, hfov_deg=70.0, yaw_deg=175.0, pitch_deg=25.0, roll_deg=12.0),
    "pinhole-offcentre": lambda: PinholeCamera(33, 17, 50.0, 10.0, -5.0, 0.0, cx=15.2, cy=9.7),
    "fisheye": lambda: FisheyeEquidistantCamera(48, 40, 24.0, 20.0, 19.0, north_deg=30.0),
    "fisheye-mirrored": lambda: FisheyeEquidistantCamera(32, 32, 16.0, 16.0, 15.0, fov_deg=200.0, east="right"),
    "kannala-brandt": lambda: KannalaBrandtCamera(
        50, 40, 14.0, 15.0, 25.3, 19.6, k=(0.02, -0.004, 0.001, -0.0002), yaw_deg=40.0, pitch_deg=60.0),
    "equirect": lambda: EquirectangularCamera(64, 32, yaw_deg=33.0),
    "one-pixel": lambda: PinholeCamera(1, 1, hfov_deg=10.0, yaw_deg=90.0, pitch_deg=45.0),
}


@pytest.mark.parametrize("name", sorted(CAMERAS))
def test_round_trip_pixel_centres(name):
    cam = CAMERAS[name]()
    dirs = cam.directions()
    assert dirs.shape == (cam.height, cam.width, 3)
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=-1), 1.0, atol=1e-12)
    cols, rows, valid = cam.project(dirs)
    mask = np.asarray(cam.valid_mask())
    assert mask.any()
    expect_c = np.arange(cam.width)[None, :] + 0.5
    expect_r = np.arange(cam.height)[:, None] + 0.5
    np.testing.assert_allclose(np.asarray(cols)[mask], np.broadcast_to(expect_c, mask.shape)[mask], atol=1e-7)
    np.testing.assert_allclose(np.asarray(rows)[mask], np.broadcast_to(expect_r, mask.shape)[mask], atol=1e-7)
    assert np.asarray(valid)[mask].all()
    assert np.isfinite(np.asarray(dirs)).all()


def test_pinhole_axis_is_yaw_pitch():
    cam = PinholeCamera(40, 30, 60.0, yaw_deg=175.0, pitch_deg=25.0, roll_deg=33.0)
    axis = cam.pixel_directions(20.0, 15.0)
    np.testing.assert_allclose(axis, world_dir(65.0, 175.0), atol=1e-12)
    # Left/right edge centres subtend hfov.
    left, right = cam.pixel_directions(0.0, 15.0), cam.pixel_directions(40.0, 15.0)
    assert np.isclose(np.degrees(np.arccos(np.dot(left, right))), 60.0)


def test_pinhole_right_and_roll():
    level = PinholeCamera(21, 21, 60.0, yaw_deg=0.0, pitch_deg=0.0)
    right = level.pixel_directions(21.0, 10.5)
    assert right[0] > 0.4 and abs(right[2]) < 1e-12          # image-right is east when facing north
    top = level.pixel_directions(10.5, 0.0)
    assert top[2] > 0.4                                      # row 0 is up
    rolled = PinholeCamera(21, 21, 60.0, yaw_deg=0.0, pitch_deg=0.0, roll_deg=90.0)
    # Camera banked clockwise by 90 deg: image-right now points down.
    assert rolled.pixel_directions(21.0, 10.5)[2] < -0.4


def test_fisheye_centre_is_zenith_and_north_up():
    cam = FisheyeEquidistantCamera(101, 101, 50.5, 50.5, 50.0)
    np.testing.assert_allclose(cam.pixel_directions(50.5, 50.5), [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(cam.pixel_directions(50.5, 0.5), world_dir(90.0, 0.0), atol=1e-12)    # north up
    np.testing.assert_allclose(cam.pixel_directions(0.5, 50.5), world_dir(90.0, 90.0), atol=1e-12)   # east left
    np.testing.assert_allclose(cam.pixel_directions(50.5, 25.5), world_dir(45.0, 0.0), atol=1e-12)
    mirrored = FisheyeEquidistantCamera(101, 101, 50.5, 50.5, 50.0, east="right")
    np.testing.assert_allclose(mirrored.pixel_directions(100.5, 50.5), world_dir(90.0, 90.0), atol=1e-12)
    turned = FisheyeEquidistantCamera(101, 101, 50.5, 50.5, 50.0, north_deg=90.0)
    np.testing.assert_allclose(turned.pixel_directions(100.5, 50.5), world_dir(90.0, 0.0), atol=1e-12)
    mask = np.asarray(cam.valid_mask())
    assert mask[50, 50] and not mask[0, 0] and np.isfinite(np.asarray(cam.directions())).all()


def test_equirect_rows_and_left_edge():
    cam = EquirectangularCamera(360, 180, yaw_deg=33.0)
    dirs = np.asarray(cam.directions())
    assert dirs[0, :, 2].min() > np.cos(np.deg2rad(1.0))       # top row next to the zenith
    assert dirs[-1, :, 2].max() < -np.cos(np.deg2rad(1.0))
    np.testing.assert_allclose(cam.pixel_directions(0.0, 90.0), world_dir(90.0, 33.0), atol=1e-12)
    np.testing.assert_allclose(cam.pixel_directions(90.0, 90.0), world_dir(90.0, 123.0), atol=1e-12)


def test_rotation_equals_yaw_pitch_roll():
    rot = rotation_from_yaw_pitch_roll(120.0, 30.0, -15.0)
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(rot), 1.0)
    a = PinholeCamera(20, 10, 45.0, 120.0, 30.0, -15.0)
    b = PinholeCamera(20, 10, 45.0, rotation=np.asarray(rot))
    np.testing.assert_allclose(a.directions(), b.directions(), atol=1e-12)
    kb = KannalaBrandtCamera(20, 10, 8.0, 8.0, 10.0, 5.0, yaw_deg=120.0, pitch_deg=30.0, roll_deg=-15.0)
    kb_rot = KannalaBrandtCamera(20, 10, 8.0, 8.0, 10.0, 5.0, rotation=rot)
    np.testing.assert_allclose(kb.directions(), kb_rot.directions(), atol=1e-12)
    # A fisheye given a pitch-90 rotation with north up equals the default fisheye.
    fish = FisheyeEquidistantCamera(21, 21, 10.5, 10.5, 10.0)
    fish_rot = FisheyeEquidistantCamera(21, 21, 10.5, 10.5, 10.0, rotation=rotation_from_yaw_pitch_roll(180.0, 90.0, 0.0))
    np.testing.assert_allclose(fish.directions(), fish_rot.directions(), atol=1e-12)


def test_equidistant_equals_kannala_brandt_without_distortion():
    fish = FisheyeEquidistantCamera(30, 30, 15.0, 15.0, 14.0)
    f = 14.0 / (np.pi / 2)
    kb = KannalaBrandtCamera(30, 30, f, f, 15.0, 15.0, rotation=fish.rotation)
    inside = np.asarray(fish.valid_mask())
    np.testing.assert_allclose(np.asarray(fish.directions())[inside], np.asarray(kb.directions())[inside], atol=1e-12)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_edge_gradients_finite(dtype):
    """Gradients at the optical axis and the fisheye rim stay finite in both precisions."""
    tol = 1e-5 if dtype == jnp.float32 else 1e-12

    def fisheye_dirs(radius, col, row):
        cam = FisheyeEquidistantCamera(64, 64, dtype(32.0), dtype(32.0), radius)
        return cam.pixel_directions(col, row)

    jac_fisheye = jax.jit(jax.jacobian(fisheye_dirs, argnums=(0, 1, 2)))
    for col, row in [(32.0, 32.0), (32.0, 2.0), (32.0, 0.0), (0.0, 0.0)]:  # axis, inside rim, rim, outside
        args = (dtype(30.0), dtype(col), dtype(row))
        jac = jac_fisheye(*args)
        assert all(np.isfinite(np.asarray(j)).all() for j in jac)
        assert fisheye_dirs(*args).dtype == dtype

    def kb_project(direction):
        cam = KannalaBrandtCamera(64, 64, dtype(20.0), dtype(20.0), dtype(32.0), dtype(32.0),
                                  k=jnp.array([0.01, 0.0, 0.0, 0.0], dtype), rotation=jnp.eye(3, dtype=dtype))
        c, r, _ = cam.project(direction)
        return jnp.stack([c, r])

    kb_project = jax.jit(kb_project)
    jac_kb = jax.jit(jax.jacobian(kb_project))
    for d in ([0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]):
        d = jnp.array(d, dtype)
        jac = jac_kb(d)
        assert np.isfinite(np.asarray(kb_project(d))).all() and np.isfinite(np.asarray(jac)).all()
    # Moving off the axis in x moves the pixel right by fx (per unit x).
    np.testing.assert_allclose(jac_kb(jnp.array([0.0, 0.0, 1.0], dtype))[0, 0], 20.0, rtol=tol)

    def pinhole_project(direction):
        cam = PinholeCamera(8, 8, dtype(60.0), rotation=jnp.eye(3, dtype=dtype))
        c, r, _ = cam.project(direction)
        return jnp.stack([c, r])

    jac_pinhole = jax.jit(jax.jacobian(pinhole_project))
    for d in ([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]):
        assert np.isfinite(np.asarray(jac_pinhole(jnp.array(d, dtype)))).all()

    def equirect_project(direction):
        c, r, _ = EquirectangularCamera(16, 8, yaw_deg=dtype(0.0)).project(direction)
        return jnp.stack([c, r])

    jac_equirect = jax.jit(jax.jacobian(equirect_project))
    for d in ([0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]):
        assert np.isfinite(np.asarray(jac_equirect(jnp.array(d, dtype)))).all()


def test_float32_directions_dtype():
    cam = EquirectangularCamera(8, 4, yaw_deg=np.float32(10.0))
    assert cam.directions().dtype == jnp.float32
    pin = PinholeCamera(8, 4, np.float32(60.0), np.float32(0.0), np.float32(0.0), np.float32(0.0))
    assert pin.directions().dtype == jnp.float32


def test_project_marks_invisible_directions():
    cam = PinholeCamera(20, 20, 60.0, yaw_deg=0.0, pitch_deg=0.0)
    _, _, valid = cam.project(jnp.array([[0.0, -1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 1.0, 1.0]]))
    assert list(np.asarray(valid)) == [False, True, False]
    fish = FisheyeEquidistantCamera(20, 20, 10.0, 10.0, 10.0)
    _, _, valid = fish.project(jnp.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]))
    assert list(np.asarray(valid)) == [True, False]


def test_camera_from_dict_all_models():
    pin = camera_from_dict({"model": "pinhole", "width": 320, "height": 240, "hfov_deg": 60.0,
                            "yaw_deg": 175.0, "pitch_deg": 25.0, "roll_deg": 0.0})
    assert isinstance(pin, PinholeCamera) and pin.width == 320
    fish = camera_from_dict({"model": "fisheye-equidistant", "width": 64, "height": 64, "cx": 32, "cy": 32,
                             "radius_px": 30, "north_deg": 10, "east": "left"})
    assert isinstance(fish, FisheyeEquidistantCamera)
    kb = camera_from_dict({"model": "fisheye-kannala-brandt", "width": 64, "height": 48, "fx": 20, "fy": 20,
                           "cx": 32, "cy": 24, "k": [0.01, 0, 0, 0],
                           "rotation": [[1, 0, 0], [0, -1, 0], [0, 0, -1]]})
    assert isinstance(kb, KannalaBrandtCamera)
    np.testing.assert_allclose(kb.pixel_directions(32.0, 24.0), [0, 0, -1], atol=1e-12)
    pano = camera_from_dict({"model": "equirectangular", "width": 64, "height": 32, "yaw_deg": 90})
    assert isinstance(pano, EquirectangularCamera)


@pytest.mark.parametrize("bad, word", [
    ({"width": 10, "height": 10}, "model"),
    ({"model": "orthographic", "width": 10, "height": 10}, "model"),
    ({"model": "pinhole", "width": 10, "height": 10}, "hfov_deg"),
    ({"model": "pinhole", "width": -3, "height": 10, "hfov_deg": 50}, "width"),
    ({"model": "pinhole", "width": 10, "height": 10, "hfov_deg": 200}, "hfov_deg"),
    ({"model": "fisheye-equidistant", "width": 10, "height": 10, "cx": 5, "cy": 5, "radius_px": 5, "east": "up"}, "east"),
    ({"model": "fisheye-kannala-brandt", "width": 10, "height": 10, "fx": 1, "fy": 1, "cx": 5, "cy": 5,
      "k": [0.1, 0.2]}, "k"),
    ({"model": "equirectangular", "width": 10, "height": 5, "rotation": [[1, 0], [0, 1]]}, "rotation"),
    ({"model": "pinhole", "width": 10, "height": 10, "hfov_deg": "wide"}, "hfov_deg"),
])
def test_camera_from_dict_errors_are_one_line(bad, word):
    with pytest.raises(ValueError) as info:
        camera_from_dict(bad)
    message = str(info.value)
    assert "\n" not in message and word in message
