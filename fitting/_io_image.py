"""Read sky photographs and masks (OpenImageIO only) into linear float arrays.

Float files (EXR, HDR, float TIFF) are taken as linear. 8/16-bit files (PNG,
JPEG, integer TIFF) are decoded with the sRGB transfer function unless
``encoding="linear"``. Saturation is detected on the stored integer values.
Every failure is an :class:`~fitting._errors.InputError` (one line).

Example
-------
>>> img = read_image("sky.png")                      # doctest: +SKIP
>>> img.pixels.shape, img.pixels.dtype, img.saturated.sum()  # doctest: +SKIP
((240, 320, 3), dtype('float64'), 12)
"""

from __future__ import annotations

import pathlib
from dataclasses import dataclass, field

import numpy as np

from ._errors import InputError
from ._files import existing_file, file_sha256

__all__ = ["SkyImage", "read_image", "read_mask", "validate_image", "SUPPORTED_EXTENSIONS", "image_shape"]

SUPPORTED_EXTENSIONS = (".exr", ".hdr", ".tif", ".tiff", ".png", ".jpg", ".jpeg", ".pfm")
_INT_MAX = {"uint8": 255, "uint16": 65535}


@dataclass
class SkyImage:
    """A photograph as linear values.

    Attributes
    ----------
    pixels : ndarray float64 (H, W, 3)
        Linear RGB. Non-finite values are left as read; see ``nonfinite``.
    saturated : ndarray bool (H, W)
        Any channel at the format's maximum (8/16-bit) or >= ``saturation_level``.
    nonfinite : ndarray bool (H, W)
        Any channel NaN or infinite.
    bit_depth : int
        Bits per stored channel (8, 16, 32; 16 for half-float EXR).
    is_float : bool
        Whether the file stores floating-point values.
    format : str
        OpenImageIO format name (``png``, ``jpeg``, ``openexr``, ``hdr``, ``tiff``).
    encoding : str
        Transfer function that was undone: ``linear`` or ``srgb``.
    path : pathlib.Path; sha256 : str
        File and the hex SHA-256 of its bytes (provenance).
    attributes : dict
        Metadata attributes of the file (e.g. EXR header fields), name -> value.
    transparent : ndarray bool (H, W)
        Pixels whose alpha channel (when the file has one) is below fully opaque: transparent
        pixels are no sky, and partly transparent ones carry colours blended with (or
        premultiplied by) something else. :func:`validate_image` leaves them out of the fit.
    """

    pixels: np.ndarray
    saturated: np.ndarray
    nonfinite: np.ndarray
    bit_depth: int
    is_float: bool
    format: str
    encoding: str
    path: pathlib.Path
    sha256: str
    attributes: dict = field(default_factory=dict)
    transparent: np.ndarray | None = None

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width) in pixels."""
        return self.pixels.shape[:2]


def _check_path(path, what: str) -> pathlib.Path:
    p = existing_file(path, what, "image file")
    if p.suffix.lower() not in SUPPORTED_EXTENSIONS:
        raise InputError(f"{what} {p.name} has the unsupported extension {p.suffix or '(none)'!r}",
                         f"convert it to one of {', '.join(SUPPORTED_EXTENSIONS)}")
    return p


def _open_input(p: pathlib.Path, what: str):
    """An open OpenImageIO ImageInput of ``p`` (the caller closes it); InputError if it cannot be opened."""
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(p))
    if inp is None:
        msg = " ".join(oiio.geterror().split()) or "unknown error"
        raise InputError(f"cannot read {what} {p.name}: {msg}",
                         "check that the file is a complete, valid image (re-export it)")
    return inp


def _read_native(p: pathlib.Path, what: str):
    """Return (array (H, W, C) in the file's type, spec, format name)."""
    import OpenImageIO as oiio

    inp = _open_input(p, what)
    try:
        spec = inp.spec()
        fmt = inp.format_name()
        arr = inp.read_image(0, 0, 0, spec.nchannels, oiio.UNKNOWN)
        if arr is None or (hasattr(inp, "has_error") and inp.has_error):
            msg = " ".join((inp.geterror() or oiio.geterror()).split()) or "no pixel data"
            raise InputError(f"cannot decode {what} {p.name}: {msg}",
                             "the file is corrupt or truncated; re-export it")
    finally:
        inp.close()
    arr = np.asarray(arr)
    if arr.ndim == 2:
        arr = arr[:, :, None]
    return arr, spec, fmt


def _attributes(spec) -> dict:
    out = {}
    for a in spec.extra_attribs:
        try:
            v = a.value
            out[a.name] = v.tolist() if isinstance(v, np.ndarray) else v
        except Exception:  # noqa: BLE001 - exotic attribute types are skipped
            continue
    return out


def _srgb_decode(x: np.ndarray) -> np.ndarray:
    import colour

    return np.asarray(colour.models.eotf_sRGB(x), dtype=np.float64)


def _alpha_index(spec) -> int:
    """The file's alpha channel: the one its header declares, else one named ``A``; -1 without alpha."""
    names = [n.upper() for n in spec.channelnames]
    return spec.alpha_channel if spec.alpha_channel >= 0 else (names.index("A") if "A" in names else -1)


def _rgb_channels(spec, nch: int) -> list[int]:
    names = [n.upper() for n in spec.channelnames]
    if all(c in names for c in ("R", "G", "B")):
        return [names.index("R"), names.index("G"), names.index("B")]
    alpha = _alpha_index(spec)
    chans = [i for i in range(nch) if i != alpha and names[i] not in ("A", "Z")]
    return chans[:3]


def read_image(path, encoding: str | None = None, saturation_level: float | None = None) -> SkyImage:
    """Read an RGB photograph as linear float64 values.

    Parameters
    ----------
    path : str or pathlib.Path
        .exr/.hdr/.pfm/.tif (float: linear) or .png/.jpg/.tif (8/16-bit).
    encoding : {"linear", "srgb", None}
        Transfer function of the stored values. None: ``srgb`` for 8/16-bit
        files, ``linear`` for float ones.
    saturation_level : float or None
        Also flag pixels whose linear value (after decoding, in [0, 1] units
        for integer files) reaches this level in any channel.

    Returns
    -------
    SkyImage

    Raises
    ------
    InputError
        Missing/corrupt file, unsupported extension, fewer than 3 colour
        channels, unknown encoding.
    """
    if encoding not in (None, "linear", "srgb"):
        raise InputError(f"unknown image encoding {encoding!r}", "use linear or srgb")
    p = _check_path(path, "image")
    arr, spec, fmt = _read_native(p, "image")
    nch = arr.shape[2]
    chans = _rgb_channels(spec, nch)
    if len(chans) < 3:
        raise InputError(f"image {p.name} has {len(chans)} colour channel(s) ({', '.join(spec.channelnames)}); "
                         "the fit needs 3 channels (RGB)",
                         "save it as RGB (raw Bayer data must be demosaicked first, e.g. examples/haifa_allsky_to_linear.py)")
    rgb = arr[:, :, chans]
    dtype = str(rgb.dtype)
    is_float = rgb.dtype.kind == "f"
    if is_float:
        bit_depth = 8 * rgb.dtype.itemsize
        values = rgb.astype(np.float64)
        saturated = np.zeros(values.shape[:2], bool)
    elif dtype in _INT_MAX:
        vmax = _INT_MAX[dtype]
        bit_depth = 8 * rgb.dtype.itemsize
        saturated = np.any(rgb >= vmax, axis=2)
        values = rgb.astype(np.float64) / vmax
    else:
        raise InputError(f"image {p.name} stores {dtype} values", "save it as 8/16-bit integer or float")
    transparent = _transparent(arr, spec)
    enc = encoding or ("linear" if is_float else "srgb")
    nonfinite = ~np.all(np.isfinite(values), axis=2)
    if enc == "srgb":
        with np.errstate(invalid="ignore"):
            values = _srgb_decode(values)
    if saturation_level is not None:
        with np.errstate(invalid="ignore"):
            saturated |= np.any(values >= float(saturation_level), axis=2)
    return SkyImage(pixels=values, saturated=saturated, nonfinite=nonfinite, bit_depth=bit_depth,
                    is_float=is_float, format=fmt, encoding=enc, path=p, sha256=file_sha256(p),
                    attributes=_attributes(spec), transparent=transparent)


def _transparent(arr: np.ndarray, spec) -> np.ndarray:
    """(H, W) True where the file's alpha channel is below fully opaque (all False without alpha)."""
    alpha = _alpha_index(spec)
    if alpha < 0 or alpha >= arr.shape[2]:
        return np.zeros(arr.shape[:2], bool)
    a = arr[:, :, alpha]
    full = _INT_MAX.get(str(a.dtype), 1.0)
    with np.errstate(invalid="ignore"):
        return ~(a.astype(np.float64) >= 0.999 * full)


def image_shape(path) -> tuple[int, int]:
    """(height, width) of an image file from its header only (no pixels decoded); InputError like ``read_image``.

    Camera RAW files and ``.npy`` / ``.mat`` mosaics give their sensor's size (before 2x2 binning).
    """
    from ._io_raw import RAW_EXTENSIONS, mosaic_shape

    if pathlib.Path(path).suffix.lower() in RAW_EXTENSIONS + (".npy", ".mat"):
        return mosaic_shape(path)
    inp = _open_input(_check_path(path, "image"), "image")
    try:
        spec = inp.spec()
        return int(spec.height), int(spec.width)
    finally:
        inp.close()


def read_mask(path, shape) -> np.ndarray:
    """Read a mask image: True where any colour channel is non-zero (= use the pixel).

    Parameters
    ----------
    path : str or pathlib.Path
        Any readable image of the photo's size (PNG recommended). The alpha
        channel is ignored unless it is the only channel besides none.
    shape : tuple
        The image's (H, W) or (H, W, C).

    Returns
    -------
    ndarray bool (H, W)

    Example
    -------
    >>> m = read_mask("sky_mask.png", img.shape)   # doctest: +SKIP
    """
    p = _check_path(path, "mask")
    arr, spec, _ = _read_native(p, "mask")
    h, w = int(shape[0]), int(shape[1])
    if arr.shape[:2] != (h, w):
        raise InputError(f"mask {p.name} is {arr.shape[1]}x{arr.shape[0]} but the image is {w}x{h}",
                         "give a mask of the image's size")
    alpha = spec.alpha_channel
    chans = [i for i in range(arr.shape[2]) if i != alpha] or list(range(arr.shape[2]))
    a = arr[:, :, chans]
    mask = np.any((a != 0) & ~np.isnan(a), axis=2) if a.dtype.kind == "f" else np.any(a != 0, axis=2)
    if not mask.any():
        raise InputError(f"mask {p.name} marks no pixel as usable (all zero)",
                         "non-zero (white) marks pixels to use; invert the mask or give the right file")
    return mask


def validate_image(image: SkyImage, mask: np.ndarray | None = None, min_pixels: int = 16) -> np.ndarray:
    """Check that an image has enough usable pixels; return the usable mask.

    Usable = inside ``mask`` (if given), finite in every channel, not
    saturated, and opaque where the file has an alpha channel. Raises
    InputError when the image is all non-finite, all saturated, entirely
    black (no positive value), has no opaque pixel, or has fewer than
    ``min_pixels`` usable pixels.

    Returns
    -------
    ndarray bool (H, W)
    """
    name = image.path.name if image.path else "image"
    inside = np.ones(image.shape, bool) if mask is None else np.asarray(mask, bool)
    if inside.shape != image.shape:
        raise InputError(f"mask is {inside.shape[1]}x{inside.shape[0]} but {name} is "
                         f"{image.shape[1]}x{image.shape[0]}", "give a mask of the image's size")
    n_in = int(inside.sum())
    if image.transparent is not None and image.transparent.any():
        inside = inside & ~image.transparent
        if not inside.any():
            where = " inside the mask" if mask is not None else ""
            raise InputError(f"{name}: its alpha channel marks every pixel{where} as transparent",
                             "save the sky opaque (alpha 1 where there is sky), or drop the alpha channel")
    finite = inside & ~image.nonfinite
    if not finite.any():
        raise InputError(f"{name} has no finite pixel{' inside the mask' if mask is not None else ''} "
                         "(all NaN/inf)", "re-export the image; check the renderer or converter output")
    usable = finite & ~image.saturated
    if not usable.any():
        raise InputError(f"{name}: all {int(finite.sum())} finite pixels in use are saturated",
                         "use a shorter exposure (or an HDR merge)")
    pix = image.pixels[usable]
    if not np.any(pix > 0):
        raise InputError(f"{name} is black: no usable pixel has a positive value",
                         "check the exposure, the black level, or the encoding")
    n = int(usable.sum())
    if n < min_pixels:
        raise InputError(f"{name} has only {n} usable pixels of {n_in} (masked, saturated or non-finite "
                         f"ones removed); at least {min_pixels} are needed",
                         "enlarge the mask or use a better-exposed image")
    return usable
