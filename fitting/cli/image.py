"""``atmos-fit image PATH``: fit c, v (g when the aureole is in view; any of K, p_n, ssa, albedo) to a sky photograph.

Writes into ``--out DIR``: ``result.json``, ``fitted.exr`` (the fitted model
render with the fitted exposure, linear), ``residual.exr`` (per channel
(observed - fitted) / sigma; NaN where no sky), ``residual.png`` (its mean,
coloured), ``observed_vs_fitted.png`` and ``panels.png``; with ``--mcmc`` also
``chain.h5``, ``corner.png`` and ``traces.png``; with ``--sky-masks`` also ``mask_cloud.png``,
``mask_occluder.png`` and ``mask_used.png`` (the second fit's pixels, usable as ``--mask``).

Example:
    atmos-fit image sky.exr --scene scene.json --out fit/
    atmos-fit image sky.png --camera pinhole --hfov 60 --yaw 175 --pitch 25 \\
        --sun-zenith 50 --sun-azimuth 135 --free c,v --out fit/
"""

from __future__ import annotations

from ._common import (COUNT, POSITIVE, UsageError, add_fit_options, command_line,
                      make_parser, progress, run_guarded, start_fit, write_outputs)

DESCRIPTION = __doc__.split("\n\n")[0] + "\n\n" + __doc__.split("Example:")[1]


def build_parser():
    p = make_parser("image", DESCRIPTION)
    p.add_argument("path", help="sky image (.exr, .hdr, .tif, .png, .jpg); float files are linear")
    p.add_argument("--scene", metavar="FILE", help="scene JSON (sun, camera, colour, mask; docs/scene-format.md); "
                   "without it an atmos-render render.json beside the image gives sun, camera and model")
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
    d.add_argument("--max-pixels", type=COUNT, default=4096, metavar="N", help="pixel budget (default 4096)")
    d.add_argument("--gains", action="store_true", help="fit one exposure per colour channel (unknown white balance)")
    d.add_argument("--sky-masks", action="store_true",
                   help="fit twice: mask clouds (red/blue against the first fit's clear sky) and occluders (darker "
                        "than it), write mask_cloud.png, mask_occluder.png and mask_used.png beside result.json, "
                        "and fit again without them")
    d.add_argument("--noise", default="relative", choices=("relative", "poisson-gaussian"))
    d.add_argument("--rel-noise", type=POSITIVE, default=0.02, metavar="F", help="relative noise (default 0.02)")
    d.add_argument("--multiple-scattering", default="auto", metavar="auto|none|sos-fast|sos",
                   help="multiple scattering: auto (default: chosen with --model auto for the scene against an "
                        "all-physics reference) or a fixed setting")
    add_fit_options(p, "c,v; c,v,g when the aureole is in view")
    return p


def _check_sun_flags(a) -> None:
    """One-line UsageError for an incomplete or contradictory sun given by flags."""
    angles = a.sun_zenith is not None or a.sun_azimuth is not None
    place = a.lat is not None or a.lon is not None
    if a.time is not None and angles:
        raise UsageError("--time and --sun-zenith/--sun-azimuth both give the sun; fix: keep one of the two")
    if a.time is not None and (a.lat is None or a.lon is None):
        raise UsageError(f"--time needs the place too (missing {'--lat' if a.lat is None else '--lon'}); fix: add "
                         "--lat DEG --lon DEG (north and east positive)")
    if place and a.time is None:
        raise UsageError("--lat/--lon give a place but no --time; fix: add --time ISO (UTC), or give "
                         "--sun-zenith and --sun-azimuth instead")
    if angles and (a.sun_zenith is None) != (a.sun_azimuth is None):
        raise UsageError(f"{'--sun-zenith' if a.sun_zenith is None else '--sun-azimuth'} is missing; fix: give both "
                         "--sun-zenith and --sun-azimuth")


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


def main(argv=None) -> int:
    """Entry point of ``atmos-fit image``."""
    return run_guarded(_main, argv)


def _main(argv) -> int:
    a = build_parser().parse_args(argv)
    out = start_fit(a)
    import fitting

    # every input check happens here, once, before anything is compiled (one line on bad input)
    _check_sun_flags(a)
    overrides = _overrides(a, fitting.image_shape(a.path))
    model, scene = a.model, a.scene
    sidecar = fitting.sidecar_path(a.path)
    said = []  # progress lines, printed once the inputs passed every check (bad input stays one line)
    if scene is None and sidecar.is_file():
        # an atmos-render output: its sun, camera and model (flags still override the geometry)
        rendered, render_model = fitting.read_render_sidecar(sidecar)
        for key, value in overrides.items():
            rendered[key] = {**rendered[key], **value} if key == "camera" else value
        overrides = rendered
        if model == "auto":
            model = render_model
        said.append(f"using {sidecar} (atmos-render's sun, camera and model; --scene takes precedence)")
    inputs = fitting.load_image_inputs(a.path, scene, overrides=overrides, mask=a.mask)
    h, w = inputs.image.shape
    said.append(f"fitting {a.path} ({w}x{h}, budget {a.max_pixels} pixels; the first fit compiles, ~30 s) ...")
    options = dict(free=a.free, model=model, solver=a.solver, noise=fitting.NoiseModel(kind=a.noise, rel=a.rel_noise),
                   gains=a.gains, robust=a.robust, max_pixels=a.max_pixels, sun_cone_deg=a.sun_cone,
                   multistart=a.multistart, ssa=a.ssa, multiple_scattering=a.multiple_scattering,
                   argv=command_line("image", argv))
    res = fitting.fit_image(inputs, on_checked=lambda: [progress(m) for m in said], **options)
    if a.sky_masks:
        masks = fitting.sky_masks(res, inputs.usable)
        written = fitting.write_mask_images(masks, out)
        progress(f"sky masks from the first fit: {masks['facts']}; fitting again without them ...")
        res = fitting.fit_image(fitting.without_masked(inputs, masks), notes=[
            f"sky masks from a first fit against its own clear sky ({masks['facts']}): "
            f"{', '.join(p.name for p in written)} beside result.json; fitted again without them"], **options)
    res, _ = write_outputs(res, out, force=a.force, mcmc=(a.walkers, a.steps) if a.mcmc else None,
                           chain=a.chain_mode)
    print(res.summary())
    print(f"wrote {out}/result.json")
    return 0
