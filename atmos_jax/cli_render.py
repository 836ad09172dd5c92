"""``atmos-render``: render skies to linear EXR + sRGB PNG from the command line.

Subcommands:

- ``atmos-render demo [--out DIR] [--force]``: a 256 x 256 all-sky fisheye,
  sun at zenith 50 deg, azimuth 135 deg, turbidity 3, default ``Model``.
- ``atmos-render sky --out DIR [--scene scene.json] [flags]``: any camera of
  ``scene-format.md``, sun, parameters and model; flags override scene fields.

Each run writes ``DIR/sky.exr`` (linear float32 radiance, provenance in the
header), ``DIR/sky.png`` (8-bit sRGB, auto or ``--exposure`` scaled) and
``DIR/render.json`` (provenance sidecar). Existing files are kept unless
``--force``; every write is atomic. Bad input prints one line
``atmos-render: error: ...; fix: ...`` and exits with status 2.

Heavy imports (jax, OpenImageIO) happen inside functions so ``--help`` stays fast.

Example:
    $ atmos-render sky --out out/ --camera pinhole --width 320 --height 240 \\
        --hfov 60 --yaw 175 --pitch 25 --sun-zenith 50 --sun-azimuth 135 --turbidity 2.5
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from ._usage import UsageError, load_json_argument

__all__ = ["main", "build_parser", "render_to_files", "UsageError"]

PROG = "atmos-render"
OUTPUT_NAMES = ("sky.exr", "sky.png", "render.json")
DEMO = {"sun": {"zenith_deg": 50.0, "azimuth_deg": 135.0}, "turbidity": 3.0,
        "camera": {"model": "fisheye-equidistant", "width": 256, "height": 256,
                   "cx": 128.0, "cy": 128.0, "radius_px": 128.0}}

class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage dump), raised as :class:`UsageError`."""

    def error(self, message):
        raise UsageError(message, f"see '{self.prog} --help'")


def build_parser() -> argparse.ArgumentParser:
    """The ``atmos-render`` argument parser (no heavy imports)."""
    parser = _Parser(prog=PROG, description="Render daylight skies (atmos-jax) to linear EXR and sRGB PNG.")
    sub = parser.add_subparsers(dest="command", metavar="{demo,sky}")
    sub.required = True

    demo = sub.add_parser("demo", help="render a default all-sky fisheye image")
    demo.add_argument("--out", default="atmos-render-demo", help="output folder (default: %(default)s)")
    demo.add_argument("--force", action="store_true", help="overwrite existing output files")
    demo.add_argument("--float64", action="store_true", help="render in float64 (slower; default float32)")

    sky = sub.add_parser("sky", help="render a sky for a camera, sun, parameters and model",
                         description="Flags override the same fields of --scene.")
    sky.add_argument("--out", required=True, help="output folder")
    sky.add_argument("--force", action="store_true", help="overwrite existing output files")
    sky.add_argument("--scene", help="scene JSON file (sun, camera) as in scene-format.md")
    sky.add_argument("--camera-json", help="a scene-format camera object: JSON text or a .json file")
    sun = sky.add_argument_group("sun")
    sun.add_argument("--sun-zenith", type=float, metavar="DEG", help="solar zenith angle, degrees (default 50)")
    sun.add_argument("--sun-azimuth", type=float, metavar="DEG",
                     help="solar azimuth, degrees clockwise from north (default 135)")
    atm = sky.add_argument_group("atmosphere (atmos_jax.Params)")
    haze = atm.add_mutually_exclusive_group()
    haze.add_argument("--turbidity", type=float, metavar="T", help="Preetham turbidity (sets c; default 3)")
    haze.add_argument("--c", type=float, metavar="C", help="aerosol concentration factor c (eq. 12)")
    atm.add_argument("--v", type=float, help="Junge exponent v (Angstrom exponent v - 2)")
    atm.add_argument("--K", type=float, help="Mie factor K at 550 nm")
    atm.add_argument("--p-n", type=float, dest="p_n", metavar="P", help="Rayleigh depolarization factor")
    atm.add_argument("--g", type=float, help="Henyey-Greenstein asymmetry, -0.8 ... 0.95 (the range the SOS handles)")
    cam = sky.add_argument_group("camera (override scene / --camera-json fields)")
    cam.add_argument("--camera", choices=("pinhole", "fisheye-equidistant", "equirectangular"),
                     help="camera model (default fisheye-equidistant)")
    cam.add_argument("--width", type=int, help="image width, pixels")
    cam.add_argument("--height", type=int, help="image height, pixels")
    cam.add_argument("--hfov", type=float, metavar="DEG", help="pinhole horizontal field of view")
    cam.add_argument("--yaw", type=float, metavar="DEG", help="azimuth of the axis (pinhole) / left edge (panorama)")
    cam.add_argument("--pitch", type=float, metavar="DEG", help="pinhole axis elevation")
    cam.add_argument("--roll", type=float, metavar="DEG", help="pinhole roll (positive: camera turned clockwise)")
    out = sky.add_argument_group("model and output")
    out.add_argument("--model-json", metavar="JSON", help="atmos_jax.Model fields, e.g. '{\"nodes\": 16}'")
    out.add_argument("--exposure", type=float, metavar="E", help="PNG exposure multiplier (default: automatic)")
    out.add_argument("--chunk-pixels", type=int, default=65536, help="pixels per render chunk (memory bound)")
    out.add_argument("--float64", action="store_true", help="render in float64 (slower; default float32)")
    return parser


def _camera_dict(args, scene: dict) -> dict:
    """The camera object: scene, then --camera-json, then single flags."""
    cam = dict(scene.get("camera") or {})
    if args.camera_json:
        cam = load_json_argument(args.camera_json, "--camera-json")
        if not isinstance(cam, dict):
            raise UsageError("--camera-json must be a JSON object", 'give e.g. \'{"model": "pinhole", ...}\'')
    if args.camera and args.camera != cam.get("model"):
        cam = {"model": args.camera}
    cam.setdefault("model", "fisheye-equidistant")
    for flag, field in (("width", "width"), ("height", "height"), ("hfov", "hfov_deg"), ("yaw", "yaw_deg"),
                        ("pitch", "pitch_deg"), ("roll", "roll_deg")):
        if getattr(args, flag) is not None:
            cam[field] = getattr(args, flag)
    model = cam["model"]
    if model == "fisheye-equidistant":
        from ._camera import fisheye_defaults

        cam.setdefault("width", cam.get("height", 256))
        cam.setdefault("height", cam["width"])
        cam = fisheye_defaults(cam)
    elif model == "pinhole":
        cam.setdefault("width", 320)
        cam.setdefault("height", 240)
        cam.setdefault("hfov_deg", 60.0)
        if "rotation" not in cam:
            cam.setdefault("yaw_deg", 180.0)
            cam.setdefault("pitch_deg", 20.0)
    elif model == "equirectangular":
        cam.setdefault("width", 2 * cam["height"] if isinstance(cam.get("height"), int) else 1024)
        cam.setdefault("height", max(cam["width"] // 2, 1) if isinstance(cam["width"], int) else 512)
    return cam


def _sun_angles(args, scene: dict) -> tuple[float, float]:
    sun = scene.get("sun") or {}
    if not isinstance(sun, dict):
        raise UsageError("scene sun must be a JSON object", 'give "sun": {"zenith_deg": .., "azimuth_deg": ..}')
    zenith, azimuth = sun.get("zenith_deg"), sun.get("azimuth_deg")
    if args.sun_zenith is None and zenith is None and "time" in sun:
        raise UsageError("atmos-render does not compute sun positions from time and place",
                         "give --sun-zenith and --sun-azimuth (or sun.zenith_deg / sun.azimuth_deg)")
    zenith = next(v for v in (args.sun_zenith, zenith, DEMO["sun"]["zenith_deg"]) if v is not None)
    azimuth = next(v for v in (args.sun_azimuth, azimuth, DEMO["sun"]["azimuth_deg"]) if v is not None)
    for name, value in (("zenith", zenith), ("azimuth", azimuth)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value != value:
            raise UsageError(f"sun {name} must be a number, got {value!r}", f"give --sun-{name} DEG")
    if not 0.0 <= zenith <= 90.0:
        raise UsageError(f"sun zenith {zenith} deg is outside 0..90 (twilight is beyond single scattering)",
                         "give --sun-zenith between 0 and 90")
    return float(zenith), float(azimuth)


def _params(args, turbidity_default: float = 3.0):
    from . import Params
    from ._params import G_MAX, G_MIN

    fields = {name: getattr(args, name) for name in ("v", "K", "p_n", "g") if getattr(args, name, None) is not None}
    if fields.get("g") is not None and not G_MIN <= fields["g"] <= G_MAX:
        raise UsageError(f"--g {fields['g']} is outside the supported range {G_MIN:g} ... {G_MAX:g} "
                         "(the multiple-scattering solver's)", "give an asymmetry in that range such as 0.76")
    if fields.get("p_n") is not None and not 0.0 <= fields["p_n"] < 0.5:
        raise UsageError(f"--p-n {fields['p_n']} is not a plausible depolarization factor",
                         "use 0.0279 (physical) or 0.035 (seed)")
    c = getattr(args, "c", None)
    if c is not None:
        if c < 0:
            raise UsageError(f"--c {c} is negative", "give c >= 0 (e.g. 1.3e-16 for turbidity 3)")
        return Params(c=c, **fields)
    turbidity = getattr(args, "turbidity", None)
    turbidity = turbidity_default if turbidity is None else turbidity
    if not turbidity >= 1.0:
        raise UsageError(f"--turbidity {turbidity} is below 1 (a pure Rayleigh sky)", "give a turbidity of 1 or more")
    return Params.from_turbidity(turbidity, **fields)


def _model(model_json: str | None):
    from . import Model

    if not model_json:
        return Model()
    fields = load_json_argument(model_json, "--model-json")
    if not isinstance(fields, dict):
        raise UsageError("--model-json must be a JSON object", 'give e.g. \'{"geometry": "plane-parallel"}\'')
    known = set(Model.__dataclass_fields__)
    unknown = sorted(set(fields) - known)
    if unknown:
        raise UsageError(f"--model-json has unknown field(s) {', '.join(unknown)}",
                         f"use only {', '.join(sorted(known))}")
    try:
        return Model(**fields)
    except (TypeError, ValueError) as err:
        raise UsageError(f"--model-json: {err}", "see atmos_jax.Model for allowed values") from None


def _channel_names(model) -> list[str] | None:
    if model.spectral == "spectrum":
        return [f"L{w:g}nm" for w in model.band_wavelengths_nm]
    if model.spectral == "xyz":
        return ["X", "Y", "Z"]
    return None  # R, G, B


def _preview(image, model, exposure: float | None, valid):
    """Linear display values for the PNG and the exposure used."""
    import numpy as np

    from ._image_io import auto_exposure
    from ._colorimetry import xyz_to_srgb_matrix

    arr = np.asarray(image, np.float64)
    if model.spectral == "xyz":
        arr = arr @ xyz_to_srgb_matrix().T
    elif arr.shape[-1] != 3:
        arr = arr.mean(axis=-1, keepdims=True)
    scale = auto_exposure(np.maximum(arr, 0.0), valid) if exposure is None else float(exposure)
    return arr * scale, scale


def _params_dict(params) -> dict:
    import dataclasses

    # 9 significant digits: float32 values print as typed (0.6777, not 0.67769998).
    return {f.name: float(f"{float(getattr(params, f.name)):.9g}") for f in dataclasses.fields(params)}


def render_to_files(out_dir, camera_dict: dict, sun_angles, params, model, *, force: bool, argv,
                    exposure: float | None = None, chunk_pixels: int = 65536, log=print) -> dict:
    """Render and write ``sky.exr``, ``sky.png`` and ``render.json`` into ``out_dir``; returns the sidecar dict.

    Raises :class:`UsageError` for bad camera fields or existing outputs (without ``force``).
    """
    out_dir = Path(out_dir)
    targets = [out_dir / name for name in OUTPUT_NAMES]
    existing = [str(p) for p in targets if p.exists()]
    if existing and not force:
        raise UsageError(f"{existing[0]} exists (not overwritten)", "pass --force or choose another --out")
    if out_dir.exists() and not out_dir.is_dir():
        raise UsageError(f"--out {out_dir} is a file, not a folder", "give a folder path")

    import numpy as np

    from . import __version__, sun_direction
    from ._camera import camera_from_dict
    from ._image_io import OutputExistsError, write_exr, write_png_srgb, write_text_atomic
    from ._render import render

    try:
        camera = camera_from_dict(camera_dict)
    except ValueError as err:
        raise UsageError(str(err), "correct the camera field (scene file, --camera-json or flags)") from None
    if chunk_pixels < 1:
        raise UsageError(f"--chunk-pixels {chunk_pixels} must be positive", "give e.g. 65536")
    start = time.perf_counter()
    image = render(camera, sun_direction(*sun_angles), params, model, chunk_pixels=chunk_pixels)
    image = np.asarray(image)
    seconds = time.perf_counter() - start
    valid = np.asarray(camera.valid_mask())
    if not np.isfinite(image).all():
        raise RuntimeError(f"the render has {int((~np.isfinite(image)).sum())} non-finite values")
    display, scale = _preview(image, model, exposure, valid)
    provenance = {
        "command": " ".join([PROG] + list(argv)),
        "package": "atmos-jax", "version": __version__,
        "sun": {"zenith_deg": sun_angles[0], "azimuth_deg": sun_angles[1]},
        "camera": camera_dict, "params": _params_dict(params), "model": model.describe(),
        "png_exposure": scale, "render_time_s": round(seconds, 3),
        "units": "sky_radiance units of the model (1/sr per unit extraterrestrial irradiance for solar='flat')",
        "outputs": list(OUTPUT_NAMES), "shape": list(image.shape),
    }
    header = {"Software": f"atmos-jax {__version__}", "atmos:command": provenance["command"],
              "atmos:version": __version__, "atmos:params": json.dumps(provenance["params"]),
              "atmos:model": json.dumps(provenance["model"]), "atmos:camera": json.dumps(camera_dict),
              "atmos:sun": json.dumps(provenance["sun"])}
    write_exr(targets[0], image, header, overwrite=force, channel_names=_channel_names(model))
    write_png_srgb(targets[1], display, {"Software": header["Software"]}, overwrite=force)
    try:
        write_text_atomic(targets[2], json.dumps(provenance, indent=2) + "\n", overwrite=force)
    except OutputExistsError:
        raise UsageError(f"{targets[2]} exists (not overwritten)", "pass --force or choose another --out") from None
    log(f"{PROG}: wrote {targets[0]}, {targets[1]}, {targets[2]} "
        f"({camera.width}x{camera.height}, {image.shape[-1]} channels) in {seconds:.2f} s")
    return provenance


def _run(args, argv) -> int:
    if args.float64:
        import jax

        jax.config.update("jax_enable_x64", True)  # CLI process only; never on library import
    if args.command == "demo":
        params = _params(argparse.Namespace(), DEMO["turbidity"])
        sun = (DEMO["sun"]["zenith_deg"], DEMO["sun"]["azimuth_deg"])
        from . import Model

        render_to_files(args.out, dict(DEMO["camera"]), sun, params, Model(), force=args.force, argv=argv)
        return 0
    scene: dict = {}
    if args.scene:
        path = Path(args.scene)
        if not path.is_file():
            raise UsageError(f"--scene {path} not found", "give the path of an existing scene JSON file")
        scene = load_json_argument(str(path), "--scene")
        if not isinstance(scene, dict):
            raise UsageError(f"--scene {path} is not a JSON object", "see scene-format.md")
    camera = _camera_dict(args, scene)
    sun = _sun_angles(args, scene)
    params = _params(args)
    model = _model(args.model_json)
    render_to_files(args.out, camera, sun, params, model, force=args.force, argv=argv,
                    exposure=args.exposure, chunk_pixels=args.chunk_pixels)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``atmos-render``; returns the exit status (0 ok, 2 bad input, 1 failure)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = build_parser().parse_args(argv)
        return _run(args, argv)
    except SystemExit as exit_:  # --help / --version
        return int(exit_.code or 0) if not isinstance(exit_.code, str) else 2
    except UsageError as err:
        print(f"{PROG}: error: {err}", file=sys.stderr)
        return 2
    except (OSError, RuntimeError) as err:
        print(f"{PROG}: error: {' '.join(str(err).split())}; fix: check the output folder and inputs",
              file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
