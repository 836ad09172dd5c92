"""``atmos-fit image PATH``: fit c, v (and any of K, p_n, g) to a sky photograph.

Writes into ``--out DIR``: ``result.json``, ``fitted.exr`` (the fitted model
render with the fitted exposure, linear), ``residual.exr`` (per channel
(observed - fitted) / sigma; NaN where no sky), ``residual.png`` (its mean,
coloured), ``observed_vs_fitted.png`` and ``panels.png``; with ``--mcmc`` also
``chain.h5``, ``corner.png`` and ``traces.png``.

Example:
    atmos-fit image sky.exr --scene scene.json --out fit/
    atmos-fit image sky.png --camera pinhole --hfov 60 --yaw 175 --pitch 25 \\
        --sun-zenith 50 --sun-azimuth 135 --free c,v --out fit/
"""

from __future__ import annotations

from ._common import add_fit_options, command_line, make_parser, progress, run_guarded, start_fit, write_outputs

DESCRIPTION = __doc__.split("\n\n")[0] + "\n\n" + __doc__.split("Example:")[1]


def build_parser():
    p = make_parser("image", DESCRIPTION)
    p.add_argument("path", help="sky image (.exr, .hdr, .tif, .png, .jpg); float files are linear")
    p.add_argument("--scene", metavar="FILE", help="scene JSON (sun, camera, colour, mask; docs/scene-format.md)")
    g = p.add_argument_group("geometry (override the scene file)")
    g.add_argument("--camera", metavar="MODEL",
                   help="pinhole | fisheye-equidistant | equirectangular | fisheye-kannala-brandt")
    g.add_argument("--hfov", type=float, metavar="DEG", help="pinhole horizontal field of view")
    g.add_argument("--yaw", type=float, metavar="DEG", help="azimuth of the optical axis (clockwise from north)")
    g.add_argument("--pitch", type=float, metavar="DEG", help="elevation of the optical axis")
    g.add_argument("--roll", type=float, metavar="DEG", help="rotation about the optical axis")
    g.add_argument("--sun-zenith", type=float, metavar="DEG")
    g.add_argument("--sun-azimuth", type=float, metavar="DEG", help="clockwise from north")
    g.add_argument("--time", metavar="ISO", help="capture time, UTC (with --lat, --lon: computes the sun)")
    g.add_argument("--lat", type=float, metavar="DEG", help="latitude, north positive")
    g.add_argument("--lon", type=float, metavar="DEG", help="longitude, east positive")
    d = p.add_argument_group("data")
    d.add_argument("--mask", metavar="FILE", help="mask image of the same size (non-zero = use)")
    d.add_argument("--max-pixels", type=int, default=4096, metavar="N", help="pixel budget (default 4096)")
    d.add_argument("--gains", action="store_true", help="fit one exposure per colour channel (unknown white balance)")
    d.add_argument("--noise", default="relative", choices=("relative", "poisson-gaussian"))
    d.add_argument("--rel-noise", type=float, default=0.02, metavar="F", help="relative noise (default 0.02)")
    add_fit_options(p, "c,v")
    return p


def _overrides(a, image_shape) -> dict:
    over: dict = {}
    if a.sun_zenith is not None or a.sun_azimuth is not None:
        over["sun"] = {"zenith_deg": a.sun_zenith, "azimuth_deg": a.sun_azimuth}
        over["sun"] = {k: v for k, v in over["sun"].items() if v is not None}
    elif a.time is not None:
        over["sun"] = {"time": a.time, "latitude_deg": a.lat, "longitude_deg": a.lon}
    cam = {}
    if a.camera is not None:
        h, w = image_shape
        cam.update(model=a.camera, width=w, height=h)
        if a.camera == "fisheye-equidistant":
            cam.update(cx=w / 2.0, cy=h / 2.0, radius_px=min(w, h) / 2.0)
    for flag, key in (("hfov", "hfov_deg"), ("yaw", "yaw_deg"), ("pitch", "pitch_deg"), ("roll", "roll_deg")):
        if getattr(a, flag) is not None:
            cam[key] = getattr(a, flag)
    if cam:
        over["camera"] = cam
    return over


def image_outputs(result, force: bool):
    """A writer for fitted.exr / residual.exr / residual.png / panels.png."""

    def write(out):
        import warnings

        import numpy as np
        from atmos_jax._image_io import write_exr, write_png_srgb
        from atmos_jax._render import render

        from .._least_squares import params_from_theta
        from .._plots import plot_image_panels

        import jax.numpy as jnp

        ex = result.extra
        progress("rendering the fitted image ...")
        params = params_from_theta(jnp.asarray(result.theta), result.args)
        fitted = np.asarray(render(ex["camera"], jnp.asarray(ex["sun_dir"]), params, result.args.model))
        fitted = fitted * np.asarray(result.diagnostics.exposure)[None, None, :]
        observed = ex["image"].pixels
        sky = np.asarray(ex["camera"].valid_mask()) & (np.asarray(ex["camera"].directions())[..., 2] > 0)
        noise = result.noise
        sigma = noise.sigma(observed.reshape(-1, observed.shape[2]), sky.reshape(-1, 1).repeat(3, 1))
        resid = (observed - fitted) / sigma.reshape(observed.shape)
        resid = np.where(sky[..., None], resid, np.nan)
        paths = [write_exr(out / "fitted.exr", fitted, {"atmos:what": "fitted model radiance x exposure"},
                           overwrite=force),
                 write_exr(out / "residual.exr", resid, {"atmos:what": "(observed - fitted) / sigma"},
                           overwrite=force)]
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            mean = np.nanmean(resid, axis=2)
        rgb = np.stack([np.clip(mean / 4, 0, 1), np.zeros_like(mean), np.clip(-mean / 4, 0, 1)], axis=2)
        paths.append(write_png_srgb(out / "residual.png", np.nan_to_num(rgb), overwrite=force))
        paths.append(plot_image_panels(observed, fitted, mean, out / "panels.png",
                                       used_mask=result.info.mask))
        return paths

    return write


def _precheck(img, scene, a) -> None:
    """Validate geometry and mask before any progress output (bad input: one line only)."""
    from atmos_jax._camera import camera_from_dict

    from .._errors import InputError
    from .._io_image import read_mask, validate_image
    from .._parameters import parse_free

    if a.free is not None:
        parse_free(a.free)
    if scene.camera is None:
        raise InputError("no camera geometry is given for the image",
                         'add a "camera" block to the scene file, or give --camera and its flags')
    try:
        camera_from_dict(scene.camera)
    except ValueError as e:
        raise InputError(str(e)) from None
    mask_path = a.mask if a.mask is not None else scene.mask
    validate_image(img, read_mask(mask_path, img.shape) if mask_path is not None else None)


def main(argv=None) -> int:
    """Entry point of ``atmos-fit image``."""
    return run_guarded(_main, argv)


def _main(argv) -> int:
    a = build_parser().parse_args(argv)
    out = start_fit(a)
    from .._api import fit_image
    from .._io_image import read_image
    from .._observation import NoiseModel
    from .._scene import load_scene

    img_probe = read_image(a.path)
    scene = load_scene(a.scene, _overrides(a, img_probe.shape))
    img = img_probe if scene.color_encoding in (None, img_probe.encoding) else read_image(a.path, scene.color_encoding)
    _precheck(img, scene, a)
    noise = NoiseModel(kind=a.noise, rel=a.rel_noise)
    progress(f"fitting {a.path} ({img.shape[1]}x{img.shape[0]}, budget {a.max_pixels} pixels; the first fit "
             "compiles, ~30 s) ...")
    res = fit_image(img, scene, mask=a.mask, free=a.free, model=a.model, solver=a.solver, noise=noise,
                    gains=a.gains, robust=a.robust, max_pixels=a.max_pixels, sun_cone_deg=a.sun_cone,
                    multistart=a.multistart, ssa=a.ssa, argv=command_line("image", argv))
    res.noise = noise
    write_outputs(res, out, force=a.force, image_outputs=image_outputs(res, a.force),
                  mcmc=(a.walkers, a.steps) if a.mcmc else None)
    print(res.summary())
    print(f"wrote {out}/result.json")
    return 0
