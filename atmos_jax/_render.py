"""Rendering: chunked, jit-compiled sky radiance for a camera or a set of directions.

Pixels are processed in chunks with ``jax.lax.map`` so that peak memory is
set by ``chunk_pixels`` rather than the image size: a 4096 x 2048 panorama
renders in 128 chunks of 65536 pixels. The chunks are the fewest of at most
``chunk_pixels``, all of one size, the last padded (by less than one pixel per
chunk) and the result cropped. Directions are computed per chunk from pixel
indices, so the full direction image is never held.

A chunk with no pixel above the horizon (and, for cameras, inside the image)
is not computed (``lax.cond``; the model gives 0 there), nor is a tile of the
default kernel with no view above the horizon: an equirectangular panorama
pays for its sky half only. :func:`render` packs each block's lit pixels (seen
and above the horizon) first, in order, so that the dark ones (a fisheye's
corners, the ground in a tilted frame) fill whole chunks and tiles after them.

On CPU, an image or direction set of at least ``MIN_PART_PIXELS`` pixels per
core is rendered in parts, one per core, each called from a thread of its own:
XLA's CPU client runs calls made from different threads at once, while the
tiles of a ``lax.map`` run on one core (``benchmarks/results/floor.md``: the
6-node frame in two parts from two threads, against the same frame in one
call). The first part is called from the caller's thread (it compiles); the
values are those of one call.

With the package's model, :func:`render` cuts the image into blocks of a power
of two of pixels (``_block_pixels``) and keeps two programs across processes
(``persistent_call``): the block's directions, one small program per camera
shape, and the block's radiance, one per model configuration and block size,
whatever the camera. A new image size then compiles only the small one (the
radiance program of a 256 x 256 photo serves every image of 32,769-65,536
pixels). Under a transformation (``jax.grad``, ``vmap``, an outer ``jit``), and
with a ``radiance_fn``, it is one ``equinox.filter_jit`` program per camera
shape, model and chunk size, as :func:`render_directions` is. Both functions
are differentiable with respect to ``params`` (and the camera's and sun's float
parameters).

Example:
    >>> from atmos_jax import FisheyeEquidistantCamera, Model, Params, sun_direction
    >>> cam = FisheyeEquidistantCamera(16, 16, 8.0, 8.0, 8.0)
    >>> model = Model(geometry="plane-parallel", nodes=2)
    >>> image = render(cam, sun_direction(50.0, 135.0), Params.from_turbidity(3.0), model)
    >>> image.shape        # (16, 16, model.n_channels)
    (16, 16, 3)
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._constants import HORIZON_TOLERANCE
from ._export_cache import is_traced, persistent_call
from ._numerics import float_array
from ._parts import MIN_PART_PIXELS, call_in_threads, check_threads, most_threads, n_parts, program_signature
from ._sky import multiple_scattering_at, sky_radiance, solve_multiple_scattering

__all__ = ["render", "render_directions"]

DEFAULT_CHUNK_PIXELS = 65536
def _chunk_layout(n_pixels: int, chunk_pixels: int) -> tuple[int, int]:
    """(chunk size, number of chunks) covering ``n_pixels``: the fewest chunks of at most ``chunk_pixels``, all
    of one size, so the padding is less than one pixel per chunk (65,537 directions were two chunks of 65,536,
    half of them padding)."""
    if chunk_pixels < 1:
        raise ValueError(f"chunk_pixels must be a positive integer, got {chunk_pixels}")
    n = max(int(n_pixels), 1)
    n_chunks = -(-n // int(chunk_pixels))
    return -(-n // n_chunks), n_chunks


def _map_chunks(fn, n_pixels: int, chunk_pixels: int):
    """Apply ``fn(flat_indices (chunk,)) -> (chunk, C)`` over all pixels; returns (n_pixels, C)."""
    chunk, n_chunks = _chunk_layout(n_pixels, chunk_pixels)
    # Padding repeats the last real pixel: its direction and radiance are finite.
    indices = jnp.minimum(jnp.arange(chunk * n_chunks), max(n_pixels - 1, 0)).reshape(n_chunks, chunk)
    if n_chunks == 1:
        out = fn(indices[0])[None]
    else:
        # each step returns its chunk channel-major, (C, chunk): the model computes channels
        # x pixels, and a (chunk, C) result would make XLA fuse the transpose into the band
        # loop (a transposing loop that runs 2-3x slower on CPU); the one transpose after the
        # loop is a cheap copy
        out = jax.lax.map(lambda i: jnp.moveaxis(fn(i), 0, -1), indices)
        out = jnp.moveaxis(out, -1, 1)
    return out.reshape((n_chunks * chunk,) + out.shape[2:])[:n_pixels]


def _radiance_unless_dark(radiance_fn, view_dirs, sun_dir, params, model, seen, skip_dark: bool):
    """``radiance_fn(...)`` for a chunk, or zeros without computing when no pixel is ``seen``.

    Only for the package's ``sky_radiance`` (``skip_dark``), which is 0 below the horizon and
    returns ``(chunk, model.n_channels)`` in the directions' float dtype; ``seen``: (chunk,) pixels
    that may be lit (above the horizon, inside the image).
    """
    def compute():
        return radiance_fn(view_dirs, sun_dir, params, model)

    if not skip_dark:
        return compute()
    lit = seen & (view_dirs[:, 2] >= -HORIZON_TOLERANCE)
    dark = jnp.zeros((view_dirs.shape[0], model.n_channels), float_array(view_dirs).dtype)
    return jax.lax.cond(jnp.any(lit), compute, lambda: dark)


def _with_one_field(radiance_fn, sun_dir, params, model, package_model: bool):
    """The package's ``sky_radiance`` (``package_model``) with multiple scattering: its field solved ONCE here
    (outside the chunk loop) and evaluated per chunk; anything else unchanged."""
    if not package_model or model.multiple_scattering == "none":
        return radiance_fn
    field = solve_multiple_scattering(sun_dir, params, model)
    single = model.replace(multiple_scattering="none")

    def radiance(view_dirs, sun, p, m):
        return sky_radiance(view_dirs, sun, p, single) + multiple_scattering_at(view_dirs, sun, field, m)

    return radiance


def _pixel_rays(camera, flat_index, dtype, mask_invalid: bool):
    """View directions of the row-major pixels ``flat_index`` of ``camera`` (their centres, in ``dtype``) and
    which are valid for the camera (all with ``mask_invalid`` off)."""
    rows = (flat_index // camera.width).astype(dtype) + 0.5
    cols = (flat_index % camera.width).astype(dtype) + 0.5
    valid = camera.pixel_valid(cols, rows) if mask_invalid else jnp.ones(flat_index.shape, bool)
    return camera.pixel_directions(cols, rows), valid


def _chunked_radiance(flat_dirs, seen, sun_dir, params, model, chunk_pixels, radiance_fn, skip_dark):
    """(P, C) ``radiance_fn`` at the (P, 3) ``flat_dirs`` in chunks of ``chunk_pixels`` (``_map_chunks``), a
    chunk with no ``seen`` pixel above the horizon skipped when ``skip_dark`` (``_radiance_unless_dark``)."""
    def chunk_fn(index):
        return _radiance_unless_dark(radiance_fn, flat_dirs[index], sun_dir, params, model, seen[index], skip_dark)

    return _map_chunks(chunk_fn, flat_dirs.shape[0], chunk_pixels)


@eqx.filter_jit
def _render_jit(camera, sun_dir, params, model, chunk_pixels, mask_invalid, radiance_fn, skip_dark):
    width, height = camera.width, camera.height
    dtype = jnp.result_type(camera.dtype, sun_dir)
    radiance_fn = _with_one_field(radiance_fn, jnp.asarray(sun_dir, dtype), params, model, skip_dark)

    def render_chunk(flat_index):
        view_dirs, valid = _pixel_rays(camera, flat_index, dtype, mask_invalid)
        radiance = _radiance_unless_dark(radiance_fn, view_dirs, sun_dir, params, model, valid, skip_dark)
        if mask_invalid:
            radiance = jnp.where(valid[:, None], radiance, jnp.zeros_like(radiance))
        return radiance

    flat = _map_chunks(render_chunk, width * height, chunk_pixels)
    return flat.reshape((height, width) + flat.shape[1:])


def render(
    camera,
    sun_dir: Float[Array, "3"],
    params,
    model,
    *,
    chunk_pixels: int = DEFAULT_CHUNK_PIXELS,
    mask_invalid: bool = True,
    radiance_fn=None,
    threads: int | None = None,
) -> Float[Array, "height width n_channels"]:
    """Sky radiance seen by every pixel of ``camera``.

    Args:
        camera: any camera of ``atmos_jax`` (``PinholeCamera``,
            ``FisheyeEquidistantCamera``, ``KannalaBrandtCamera``,
            ``EquirectangularCamera``).
        sun_dir: (3,) unit world vector toward the sun (``atmos_jax.sun_direction``).
        params: the ``Params`` pytree (differentiable).
        model: the static ``Model`` configuration (hashable; ``model.n_channels``).
        chunk_pixels: pixels per ``lax.map`` step; bounds peak memory.
        mask_invalid: zero pixels the camera does not see (outside a fisheye's
            image circle). Below-horizon pixels are left to ``sky_radiance``.
        radiance_fn: stand-in for ``atmos_jax.sky_radiance`` with the same
            signature ``(view_dirs, sun_dir, params, model) -> (..., n_channels)``
            (tests, custom models); default the package's.
        threads: on CPU, with concrete inputs (and, for ``render``, the package's model), the image's parts
            are called from up to this many threads at once (None: one per core this process may use; 1: one
            after another). The values do not depend on it.

    Returns:
        (height, width, n_channels) radiance in the units of ``sky_radiance``.

    Example:
        >>> from atmos_jax import EquirectangularCamera, Model, Params, sun_direction
        >>> cam = EquirectangularCamera(32, 16)           # e.g. (4096, 2048) for a full panorama
        >>> model = Model(geometry="plane-parallel", nodes=2)
        >>> render(cam, sun_direction(60.0, 200.0), Params(), model, chunk_pixels=256).shape
        (16, 32, 3)
    """
    sun_dir = jnp.asarray(sun_dir)
    if chunk_pixels < 1:
        raise ValueError(f"chunk_pixels must be a positive integer, got {chunk_pixels}")
    check_threads(threads)
    if radiance_fn is not None:
        return _render_jit(camera, sun_dir, params, model, int(chunk_pixels), bool(mask_invalid), radiance_fn, False)
    if is_traced((camera, sun_dir, params)):
        # under a transformation (grad, vmap, an outer jit): one traced program, differentiable throughout
        return _render_jit(camera, sun_dir, params, model, int(chunk_pixels), bool(mask_invalid), sky_radiance, True)
    return _render_blocks(camera, sun_dir, params, model, int(chunk_pixels), bool(mask_invalid), threads)


#: A render's pixels go through the model in blocks of a power of two of pixels, at least this many ...
_MIN_BLOCK_PIXELS = 1024
#: ... and at most this many: the block's program is shaped by the block alone, not by the image, so every image
#: whose pixel count rounds up to the same power of two (and every larger one, in blocks of this size) shares it.
_MAX_BLOCK_PIXELS = 1 << 20


def _block_pixels(n_pixels: int) -> int:
    """The pixels per block :func:`render` gives an image of ``n_pixels``: the power of two at or above it,
    within [``_MIN_BLOCK_PIXELS``, ``_MAX_BLOCK_PIXELS``] (a block at most twice the image, and so at most
    twice its work)."""
    size = 1 << max(int(n_pixels) - 1, 0).bit_length()
    return int(min(max(size, _MIN_BLOCK_PIXELS), _MAX_BLOCK_PIXELS))


def _render_blocks(camera, sun_dir, params, model, chunk_pixels: int, mask_invalid: bool, threads: int | None):
    """:func:`render` with the package's ``sky_radiance`` on concrete inputs: the image in blocks of
    ``_block_pixels`` pixels, each through two programs kept across processes (``persistent_call``):
    the block's directions and which pixels are seen (one small program per camera shape), and their
    radiance (one program per model and block size, whatever the camera: the costly compile, shared by
    every image size in the block's range; the multiple-scattering field is solved once per block). On CPU
    the blocks are halved down to one per thread (``most_threads``; never below ``MIN_PART_PIXELS``: the sizes
    in a block's range still share one program) and called from ``threads`` threads (``call_in_threads``)."""
    width, height = int(camera.width), int(camera.height)
    n = width * height
    dtype = jnp.result_type(camera.dtype, sun_dir)
    sun = jnp.asarray(sun_dir, dtype)
    block = _block_pixels(n)
    while block // 2 >= MIN_PART_PIXELS and -(-n // block) < most_threads(threads):  # a block per thread, at
        block //= 2  # least (by the block alone: every size in the block's range halves the same)
    chunk = min(chunk_pixels, block)
    starts = range(0, max(n, 1), block)

    def one_block(start):
        dirs, seen = persistent_call(_block_directions, camera, jnp.asarray(start, jnp.int32), n, block,
                                     bool(mask_invalid), jnp.dtype(dtype).name)
        return persistent_call(_block_radiance, dirs, seen, sun, params, model, chunk)

    static = ("blocks", model, block, chunk, n, bool(mask_invalid), jnp.dtype(dtype).name)
    parts = call_in_threads([functools.partial(one_block, start) for start in starts], threads,
                            lambda: program_signature(static, (camera, sun, params)))
    parts = [part if start + block <= n else part[: n - start] for start, part in zip(starts, parts)]  # the last cut
    flat = parts[0] if len(parts) == 1 else jnp.concatenate(parts)
    return flat.reshape((height, width) + flat.shape[1:])


def _block_directions(camera, start, n_pixels: int, block: int, mask_invalid: bool, dtype_name: str):
    """(block, 3) view directions of the pixels ``start ...`` of ``camera`` (row-major; past the image's
    ``n_pixels``, its last pixel again) and (block,) which of them are seen: in the image and, with
    ``mask_invalid``, valid for the camera."""
    dtype = jnp.dtype(dtype_name)
    flat = start + jnp.arange(block, dtype=start.dtype)
    view_dirs, valid = _pixel_rays(camera, jnp.minimum(flat, max(n_pixels - 1, 0)), dtype, mask_invalid)
    return view_dirs.astype(dtype), valid & (flat < n_pixels)


def _block_radiance(view_dirs, seen, sun_dir, params, model, chunk_pixels: int):
    """``sky_radiance`` at a block's ``view_dirs`` (0 where not ``seen``), in chunks of ``chunk_pixels``
    (``lax.map``; a chunk with no seen pixel above the horizon skipped); the multiple-scattering field
    solved once for the block."""
    radiance_fn = _with_one_field(sky_radiance, sun_dir, params, model, True)
    lit = seen & (view_dirs[:, 2] >= -HORIZON_TOLERANCE)
    slot, n_lit = _lit_first(lit)
    packed_lit = jnp.arange(lit.shape[0]) < n_lit
    down = jnp.asarray([0.0, 0.0, -1.0], view_dirs.dtype)  # the dark pixels' view: their tiles are skipped
    packed = jnp.where(packed_lit[:, None], view_dirs.at[slot].set(view_dirs, unique_indices=True), down)
    out = _chunked_radiance(packed, packed_lit, sun_dir, params, model, chunk_pixels, radiance_fn, True)[slot]
    return jnp.where(lit[:, None], out, jnp.zeros_like(out))


def _lit_first(lit):
    """Each pixel's slot when the ``lit`` ones are packed first, in order, and the others after them, in order
    (a permutation), and the number of lit pixels."""
    n_lit_through = jnp.cumsum(lit)  # its last entry is the lit count: no second pass to sum them
    n_lit_before, n_lit = n_lit_through - lit, n_lit_through[-1]
    return jnp.where(lit, n_lit_before, n_lit + jnp.arange(lit.shape[0]) - n_lit_before), n_lit


@eqx.filter_jit
def _render_directions_jit(view_dirs, sun_dir, params, model, chunk_pixels, radiance_fn, skip_dark):
    batch_shape = view_dirs.shape[:-1]
    flat_dirs = view_dirs.reshape(-1, 3)
    n = flat_dirs.shape[0]
    radiance_fn = _with_one_field(radiance_fn, jnp.asarray(sun_dir, float_array(view_dirs).dtype), params, model,
                                  skip_dark and n > 0)
    if n == 0:
        probe = radiance_fn(jnp.zeros((1, 3), view_dirs.dtype).at[:, 2].set(1.0), sun_dir, params, model)
        return jnp.zeros(batch_shape + probe.shape[1:], probe.dtype)

    flat = _chunked_radiance(flat_dirs, jnp.ones((n,), bool), sun_dir, params, model, chunk_pixels, radiance_fn,
                             skip_dark)
    return flat.reshape(batch_shape + flat.shape[1:])


def render_directions(
    view_dirs: Float[Array, "*batch 3"],
    sun_dir: Float[Array, "3"],
    params,
    model,
    *,
    chunk_pixels: int = DEFAULT_CHUNK_PIXELS,
    radiance_fn=None,
    threads: int | None = None,
) -> Float[Array, "*batch n_channels"]:
    """Sky radiance for arbitrary view directions, chunked like :func:`render`.

    Args:
        view_dirs: (..., 3) unit world vectors (x east, y north, z up).
        sun_dir: (3,) unit world vector toward the sun.
        params, model, chunk_pixels, radiance_fn, threads: as in :func:`render` (the directions' parts
            are of one size, the last starting early to end at the last direction: one program for all).

    Returns:
        (..., n_channels) radiance.

    Example:
        >>> dirs = jnp.array([[0.0, 0.0, 1.0], [0.0, 0.8, 0.6]])
        >>> from atmos_jax import Model, Params, sun_direction
        >>> model = Model(geometry="plane-parallel", nodes=2)
        >>> render_directions(dirs, sun_direction(30.0, 90.0), Params(), model).shape   # (2, C)
        (2, 3)
    """
    fn = sky_radiance if radiance_fn is None else radiance_fn
    view_dirs = jnp.asarray(view_dirs)
    if view_dirs.shape[-1:] != (3,):
        raise ValueError(f"view_dirs must have shape (..., 3), got {view_dirs.shape}")
    check_threads(threads)
    sun_dir = jnp.asarray(sun_dir)
    n = view_dirs.size // 3
    parts = 1 if is_traced((view_dirs, sun_dir, params)) else n_parts(n, threads)
    if parts == 1:
        return _render_directions_jit(view_dirs, sun_dir, params, model, int(chunk_pixels), fn, radiance_fn is None)
    flat = view_dirs.reshape(-1, 3)
    size = -(-n // parts)
    starts = [min(i * size, n - size) for i in range(parts)]  # the last part ends at the last direction
    calls = [functools.partial(_directions_part, flat, jnp.asarray(start, jnp.int32), size, sun_dir, params, model,
                               int(chunk_pixels), fn, radiance_fn is None) for start in starts]
    out = call_in_threads(calls, threads, lambda: program_signature(
        ("directions", model, size, int(chunk_pixels), fn), (flat, sun_dir, params)))
    return _joined(tuple(out), tuple(i * size - start for i, start in enumerate(starts)), view_dirs.shape[:-1])


@eqx.filter_jit
def _directions_part(flat_dirs, start, size: int, sun_dir, params, model, chunk_pixels: int, radiance_fn,
                     skip_dark: bool):
    """:func:`render_directions`' radiance at the ``size`` directions of ``flat_dirs`` from ``start`` (traced:
    one program for every part of a direction set)."""
    part = jax.lax.dynamic_slice(flat_dirs, (start, jnp.zeros_like(start)), (size, 3))
    return _render_directions_jit(part, sun_dir, params, model, chunk_pixels, radiance_fn, skip_dark)


@eqx.filter_jit
def _joined(parts, skips, batch_shape):
    """The parts' radiances joined into ``batch_shape + (C,)``, the first ``skips[i]`` rows of part ``i`` left
    out (they repeat the part before)."""
    flat = jnp.concatenate([part[skip:] for part, skip in zip(parts, skips)])
    return flat.reshape(tuple(batch_shape) + flat.shape[1:])
