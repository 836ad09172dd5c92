"""Chunked rendering: chunked == unchunked, gradients, a large panorama, the real model."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from atmos_jax import EquirectangularCamera, FisheyeEquidistantCamera, PinholeCamera, render, render_directions

from ._jaxprs import equations


class StandInParams(eqx.Module):
    c: jax.Array
    g: jax.Array


class StandInModel(eqx.Module):
    n_channels: int = eqx.field(static=True, default=3)


def stand_in_sky(view_dirs, sun_dir, params, model):
    """A cheap smooth 'sky': Rayleigh-like phase times a zenith gradient, 0 below the horizon."""
    cos_t = view_dirs @ sun_dir
    up = jnp.maximum(view_dirs[..., 2], 0.0)
    base = params.c * (1.0 + cos_t**2) * (0.2 + up) + params.g * cos_t
    scale = jnp.arange(1, model.n_channels + 1, dtype=view_dirs.dtype)
    return jnp.where(view_dirs[..., 2:3] > 0, base[..., None] * scale, 0.0)


PARAMS = StandInParams(c=jnp.asarray(1.5), g=jnp.asarray(0.3))
MODEL = StandInModel()
SUN = jnp.array([0.5, -0.5, np.sqrt(0.5)])


def test_chunked_equals_unchunked_and_direct():
    cam = PinholeCamera(23, 17, 70.0, yaw_deg=135.0, pitch_deg=30.0)
    whole = render(cam, SUN, PARAMS, MODEL, chunk_pixels=10_000, radiance_fn=stand_in_sky)
    chunked = render(cam, SUN, PARAMS, MODEL, chunk_pixels=50, radiance_fn=stand_in_sky)  # 391 px: padded
    direct = stand_in_sky(cam.directions(), SUN, PARAMS, MODEL)
    assert whole.shape == (17, 23, 3)
    np.testing.assert_allclose(chunked, whole, rtol=1e-13)
    np.testing.assert_allclose(whole, direct, rtol=1e-12)
    flat = render_directions(cam.directions().reshape(-1, 3), SUN, PARAMS, MODEL, chunk_pixels=37,
                             radiance_fn=stand_in_sky)
    np.testing.assert_allclose(flat.reshape(whole.shape), whole, rtol=1e-13)
    batched = render_directions(cam.directions(), SUN, PARAMS, MODEL, chunk_pixels=64, radiance_fn=stand_in_sky)
    assert batched.shape == whole.shape


def test_one_pixel_camera_and_invalid_mask():
    one = PinholeCamera(1, 1, 5.0, yaw_deg=0.0, pitch_deg=45.0)
    image = render(one, SUN, PARAMS, MODEL, radiance_fn=stand_in_sky)
    assert image.shape == (1, 1, 3) and np.isfinite(np.asarray(image)).all()
    fish = FisheyeEquidistantCamera(20, 20, 10.0, 10.0, 9.0, fov_deg=220.0)
    image = np.asarray(render(fish, SUN, PARAMS, MODEL, chunk_pixels=64, radiance_fn=stand_in_sky))
    mask = np.asarray(fish.valid_mask())
    assert (image[~mask] == 0).all() and (image[mask[..., None].repeat(3, -1)] != 0).any()


def test_render_is_differentiable_wrt_params():
    cam = FisheyeEquidistantCamera(12, 12, 6.0, 6.0, 6.0)

    def loss(params):
        return jnp.sum(render(cam, SUN, params, MODEL, chunk_pixels=40, radiance_fn=stand_in_sky) ** 2)

    grads = jax.grad(loss)(PARAMS)
    eps = 1e-6
    numeric = (loss(eqx.tree_at(lambda p: p.c, PARAMS, PARAMS.c + eps))
               - loss(eqx.tree_at(lambda p: p.c, PARAMS, PARAMS.c - eps))) / (2 * eps)
    np.testing.assert_allclose(grads.c, numeric, rtol=1e-6)
    assert np.isfinite(float(grads.g))


def test_large_panorama_renders_in_float32():
    # the real model (cheap configuration) over a 2048x1024 panorama (2^21 pixels), chunked; the 4096x2048 one's
    # time and memory are benchmarks.bench_scaling's
    import atmos_jax

    cam = EquirectangularCamera(2048, 1024, yaw_deg=np.float32(0.0))
    params = atmos_jax.Params.from_turbidity(3.0).astype(jnp.float32)
    model = atmos_jax.Model(geometry="plane-parallel", nodes=4)
    image = render(cam, SUN.astype(jnp.float32), params, model, chunk_pixels=1 << 18)
    assert image.shape == (1024, 2048, 3) and image.dtype == jnp.float32
    assert bool(jnp.all(image >= 0))
    assert bool(jnp.all(jnp.isfinite(image)))
    assert float(image[-1].max()) == 0.0 and float(image[0].min()) > 0.0   # below / above the horizon
    # 2 blocks of 2^20 pixels (512 rows each): the rows either side of the block boundary as the model gives them
    rows, cols = jnp.meshgrid(jnp.arange(511, 514, dtype=jnp.float32) + 0.5, jnp.arange(2048, dtype=jnp.float32) + 0.5,
                              indexing="ij")
    direct = render_directions(cam.pixel_directions(cols, rows), SUN.astype(jnp.float32), params, model)
    np.testing.assert_allclose(np.asarray(image[511:514]), np.asarray(direct), rtol=1e-5, atol=1e-7)


def test_bad_arguments():
    cam = PinholeCamera(4, 4, 30.0)
    with pytest.raises(ValueError, match="chunk_pixels"):
        render(cam, SUN, PARAMS, MODEL, chunk_pixels=0, radiance_fn=stand_in_sky)
    with pytest.raises(ValueError, match="view_dirs"):
        render_directions(jnp.zeros((4, 2)), SUN, PARAMS, MODEL, radiance_fn=stand_in_sky)


def test_real_model_small_render():
    model_module = pytest.importorskip("atmos_jax")
    from atmos_jax import Params, sun_direction

    model = model_module.Model(geometry="plane-parallel", nodes=2)
    cam = FisheyeEquidistantCamera(16, 16, 8.0, 8.0, 8.0)
    sun = sun_direction(50.0, 135.0)
    image = render(cam, sun, Params.from_turbidity(3.0), model, chunk_pixels=100)
    assert image.shape == (16, 16, model.n_channels)
    values = np.asarray(image)[np.asarray(cam.valid_mask())]
    assert np.isfinite(values).all() and (values >= 0).all() and values.max() > 0
    direct = jax.jit(model_module.sky_radiance, static_argnums=3)(cam.directions(), sun, Params.from_turbidity(3.0), model)
    inside = np.asarray(cam.valid_mask())
    np.testing.assert_allclose(np.asarray(image)[inside], np.asarray(direct)[inside], rtol=1e-10, atol=1e-14)


def test_real_model_gradient_through_render():
    model_module = pytest.importorskip("atmos_jax")
    from atmos_jax import Params, sun_direction

    model = model_module.Model(geometry="plane-parallel", nodes=2)
    cam = PinholeCamera(4, 3, 60.0, yaw_deg=300.0, pitch_deg=20.0)
    sun = sun_direction(50.0, 135.0)

    def total(params):
        return jnp.sum(render(cam, sun, params, model, chunk_pixels=5))

    grads = jax.grad(total)(Params.from_turbidity(3.0))
    values = [float(x) for x in jax.tree_util.tree_leaves(grads)]
    assert all(np.isfinite(values)) and grads.c != 0 and grads.g != 0


def test_chunks_below_the_horizon_are_skipped_with_the_same_result_and_gradient():
    """Default sky_radiance: dark chunks are not computed (lax.cond); the result and gradient equal the full run."""
    from atmos_jax import Model, Params, sky_radiance, sun_direction

    model = Model(geometry="plane-parallel", nodes=2)
    cam = EquirectangularCamera(8, 8)  # the lower 4 rows look below the horizon: chunks of 16 skip 2 of 4
    sun = sun_direction(60.0, 100.0)
    p = Params.from_turbidity(3.0)
    skipped = render(cam, sun, p, model, chunk_pixels=16)
    computed = render(cam, sun, p, model, chunk_pixels=16, radiance_fn=sky_radiance)  # custom fn: never skipped
    # equal to rounding: the two programs are compiled apart, and XLA may fuse (and so round) them differently
    np.testing.assert_allclose(np.asarray(skipped), np.asarray(computed), rtol=1e-14, atol=0)
    assert np.asarray(skipped)[:4].max() > 0 and np.asarray(skipped)[4:].max() == 0
    dirs = cam.directions()
    np.testing.assert_allclose(np.asarray(render_directions(dirs, sun, p, model, chunk_pixels=16)),
                               np.asarray(skipped), rtol=1e-14, atol=0)
    g1 = jax.grad(lambda q: jnp.sum(render(cam, sun, q, model, chunk_pixels=16)))(p)
    g2 = jax.grad(lambda q: jnp.sum(render(cam, sun, q, model, chunk_pixels=16, radiance_fn=sky_radiance)))(p)
    np.testing.assert_allclose(float(g1.c), float(g2.c), rtol=1e-12)
    assert float(g1.c) != 0


def test_multiple_scattering_render_solves_the_field_once_and_equals_the_model():
    """With multiple scattering, a chunked render solves the SOS field once per frame (outside the chunk loop)
    and gives sky_radiance's values (a plane-parallel model: the chunks change nothing else)."""
    import atmos_jax as aj

    model = aj.Model(geometry="plane-parallel", nodes=2, multiple_scattering="sos:2,4,2,4")
    sun = aj.sun_direction(50.0, 135.0)
    p = aj.Params(ground_albedo=0.2)
    rng = np.random.default_rng(0)
    d = rng.standard_normal((300, 3))
    d[:, 2] = np.abs(d[:, 2]) - 0.1  # a few below the horizon
    d = jnp.asarray(d / np.linalg.norm(d, axis=1, keepdims=True))
    ref = eqx.filter_jit(aj.sky_radiance)(d, sun, p, model)
    np.testing.assert_allclose(render_directions(d, sun, p, model, chunk_pixels=64), ref, rtol=1e-12, atol=1e-14)
    # the field alone, evaluated from one solve, is the model's multiple-scattered part
    parts = eqx.filter_jit(lambda: aj.sky_radiance(d, sun, p, model.replace(multiple_scattering="none"))
                           + aj.multiple_scattering_at(d, sun, aj.solve_multiple_scattering(sun, p, model), model))
    np.testing.assert_allclose(parts(), ref, rtol=1e-12, atol=1e-14)
    # one SOS solve per frame: the chunk loop (a scan of length 5 = ceil(300 / 64)) holds no loop of its own,
    # the SOS order series (a scan) runs outside it
    jaxpr = jax.make_jaxpr(lambda pp: render_directions(d, sun, pp, model, chunk_pixels=64))(p)
    chunk_loops = [e for e in equations(jaxpr.jaxpr) if e.primitive.name == "scan" and e.params["length"] == 5]
    assert len(chunk_loops) == 1
    loops = lambda js: sum(e.primitive.name in ("scan", "while") for e in js)  # noqa: E731
    # the chunk loop's body holds as many loops as that of the single-scattering render: none from the SOS
    single_jaxpr = jax.make_jaxpr(lambda pp: render_directions(d, sun, pp, model.replace(multiple_scattering="none"),
                                                               chunk_pixels=64))(p)
    single_loops = [e for e in equations(single_jaxpr.jaxpr) if e.primitive.name == "scan" and e.params["length"] == 5]
    assert (loops(equations(chunk_loops[0].params["jaxpr"].jaxpr))
            == loops(equations(single_loops[0].params["jaxpr"].jaxpr)))
    assert loops(equations(jaxpr.jaxpr)) > loops(equations(single_jaxpr.jaxpr))  # the SOS loop, outside the chunks


def test_render_in_blocks_equals_the_traced_program():
    """Concrete inputs go through the block programs; under jit the same render is one traced program."""
    from atmos_jax import Model, Params, sun_direction

    sun = sun_direction(55.0, 200.0)
    p = Params.from_turbidity(2.5, ground_albedo=0.2)
    small_ms = Model(geometry="plane-parallel", nodes=2, multiple_scattering="sos:2,4,2,4")  # as the test above
    for cam, mask, model in ((FisheyeEquidistantCamera(37, 29, 18.0, 14.0, 14.0), True, small_ms),
                             (PinholeCamera(23, 17, 70.0, yaw_deg=30.0, pitch_deg=35.0), False, Model(nodes=3))):
        blocks = np.asarray(render(cam, sun, p, model, chunk_pixels=300, mask_invalid=mask))
        traced = np.asarray(jax.jit(lambda q, cam=cam, mask=mask, model=model: render(
            cam, sun, q, model, chunk_pixels=300, mask_invalid=mask))(p))
        assert blocks.shape == (cam.height, cam.width, 3) and (blocks >= 0).all() and blocks.max() > 0
        np.testing.assert_allclose(blocks, traced, rtol=1e-12, atol=1e-15)
        if mask:
            assert (blocks[~np.asarray(cam.valid_mask())] == 0).all()


def test_image_sizes_in_one_block_range_share_the_radiance_program(caplog):
    """Two image sizes that round up to the same block (400 and 720 pixels: 1024) compile the costly radiance
    program once, and only the small directions program per camera shape."""
    import logging

    from atmos_jax import Model, Params, sun_direction

    model = Model(geometry="plane-parallel", nodes=3, n_bands=5)  # a configuration no other test renders
    sun, p = sun_direction(40.0, 100.0), Params()
    with caplog.at_level(logging.WARNING, logger="jax"), jax.log_compiles():
        small = render(FisheyeEquidistantCamera(20, 20, 10.0, 10.0, 10.0), sun, p, model)
        other = render(FisheyeEquidistantCamera(30, 24, 15.0, 12.0, 12.0), sun, p, model)
    compiled = [r.getMessage() for r in caplog.records if "Finished XLA compilation" in r.getMessage()]
    assert sum("_block_radiance" in m for m in compiled) == 1, compiled
    assert sum("_block_directions" in m for m in compiled) == 2, compiled
    assert small.shape == (20, 20, model.n_channels) and other.shape == (24, 30, model.n_channels)


def _backend_compiles(run):
    """``run()`` and the names of the programs XLA compiled meanwhile, in any thread (JAX's compile events)."""
    names = []

    def listen(event, duration, **kw):
        if event == "/jax/core/compile/backend_compile_duration":
            names.append(kw.get("fun_name"))

    jax.monitoring.register_event_duration_secs_listener(listen)
    try:
        out = run()
    finally:
        jax.monitoring.unregister_event_duration_listener(listen)
    return out, names


def test_parts_called_from_threads_equal_one_call_and_compile_nothing_more():
    """On CPU a large render is cut into parts called from threads: the values are those of one call, under a
    thread-local float32 context too, and a render after the first compiles nothing (each part's thread runs
    the program the first render compiled, with the caller's jax_enable_x64)."""
    from atmos_jax import Model, Params, sun_direction

    model = Model(geometry="plane-parallel", nodes=2, n_bands=4)  # a configuration no other test renders
    rng = np.random.default_rng(3)
    dirs = rng.normal(size=(70001, 3))  # two parts of 35001, the second starting one direction early
    dirs[:, 2] = np.abs(dirs[:, 2])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    sun, p = sun_direction(35.0, 80.0), Params.from_turbidity(2.5)
    with jax.enable_x64(False):  # this thread's context, not the process's (float64 in the tests)
        cam = FisheyeEquidistantCamera(260, 260, 130.0, 130.0, 130.0 / (np.pi / 2))  # 67,600 pixels: two blocks
        d32, s32, p32 = jnp.asarray(dirs, jnp.float32), jnp.asarray(sun, jnp.float32), p.astype(jnp.float32)
        one = np.asarray(render_directions(d32, s32, p32, model, threads=1))
        image_one = np.asarray(render(cam, s32, p32, model, threads=1))
        first = np.asarray(render_directions(d32, s32, p32, model, threads=2))
        image_first = np.asarray(render(cam, s32, p32, model, threads=2))
        (again, image_again), compiled = _backend_compiles(lambda: (
            np.asarray(render_directions(d32, s32, p32, model, threads=2)),
            np.asarray(render(cam, s32, p32, model, threads=2))))
    assert one.dtype == np.float32 and one.shape == (70001, model.n_channels) and (one > 0).all()
    for value in (first, again):
        np.testing.assert_allclose(value, one, rtol=1e-6, atol=0)
    for image in (image_first, image_again):
        assert image.shape == (260, 260, model.n_channels) and image.dtype == np.float32
        np.testing.assert_allclose(image, image_one, rtol=1e-6, atol=0)
    assert not [n for n in compiled if n and ("radiance" in n or "directions" in n)], compiled
    # renders from several threads of the caller's at once share the parts' pool
    import concurrent.futures

    with concurrent.futures.ThreadPoolExecutor(3) as callers:
        together = list(callers.map(lambda t: np.asarray(render_directions(jnp.asarray(dirs), sun, p, model,
                                                                           threads=t)), (1, 2, 3)))
    for value in together[1:]:
        np.testing.assert_allclose(value, together[0], rtol=1e-12, atol=0)
    # a stand-in model goes through the same parts
    many = jnp.asarray(dirs)
    np.testing.assert_allclose(np.asarray(render_directions(many, SUN, PARAMS, MODEL, radiance_fn=stand_in_sky,
                                                            threads=2)),
                               np.asarray(stand_in_sky(many, SUN, PARAMS, MODEL)), rtol=1e-12, atol=1e-15)


def test_threads_must_be_a_positive_integer():
    with pytest.raises(ValueError, match="threads"):
        render_directions(jnp.array([[0.0, 0.0, 1.0]]), SUN, PARAMS, MODEL, radiance_fn=stand_in_sky, threads=0)
    with pytest.raises(ValueError, match="threads"):
        render(PinholeCamera(2, 2, 30.0), SUN, PARAMS, MODEL, radiance_fn=stand_in_sky, threads=1.5)


def test_lit_pixels_are_packed_first_and_the_image_is_unchanged():
    """A render computes its lit pixels (seen, above the horizon) packed first, in order, so that the
    chunks and tiles after them are all dark and skipped; the image equals the directions' radiance."""
    from atmos_jax import KannalaBrandtCamera, Model, Params, sun_direction
    from atmos_jax._render import _lit_first

    lit = jnp.array([False, True, True, False, True, False])
    slot = np.asarray(_lit_first(lit)[0])
    assert slot[[1, 2, 4]].tolist() == [0, 1, 2] and slot[[0, 3, 5]].tolist() == [3, 4, 5]
    # a fisheye tilted 45 deg down from the zenith: corners outside its circle, a third of it below the horizon
    cam = KannalaBrandtCamera(64, 48, 15.0, 15.0, 32.0, 24.0, pitch_deg=45.0, theta_max_deg=90.0)
    valid = np.asarray(cam.valid_mask())
    dirs = cam.directions()
    seen_lit = valid & (np.asarray(dirs)[..., 2] >= 0)
    assert 0.3 < seen_lit.mean() < 0.7 and (valid & ~seen_lit).any()  # dark chunks once packed (of 512)
    sun, p, model = sun_direction(50.0, 160.0), Params.from_turbidity(3.0), Model(nodes=4)
    image = np.asarray(render(cam, sun, p, model, chunk_pixels=512))
    ref = np.asarray(render_directions(dirs, sun, p, model)) * valid[..., None]
    np.testing.assert_allclose(image, ref, rtol=1e-12, atol=1e-15)
    assert (image[seen_lit] > 0).all() and (image[~seen_lit] == 0).all()


def test_chunks_are_the_fewest_of_one_size_with_less_than_a_pixel_each_of_padding():
    from atmos_jax._render import _chunk_layout

    assert _chunk_layout(65537, 65536) == (32769, 2)  # not two of 65,536, half of them padding
    assert _chunk_layout(300, 64) == (60, 5) and _chunk_layout(131072, 65536) == (65536, 2)
    for n in (1, 7, 2047, 2048, 2049, 16336, 102944):
        for limit in (1, 64, 2048, 65536):
            chunk, n_chunks = _chunk_layout(n, limit)
            assert chunk <= limit and n_chunks == -(-n // limit) and 0 <= chunk * n_chunks - n < n_chunks
