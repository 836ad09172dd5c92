"""Image output: linear float32 EXR and 8-bit sRGB PNG (OpenImageIO), every file written atomically.

Each write goes to a temporary file in the destination folder, then
``os.replace`` moves it into place, so a reader never sees a half-written file
and an interrupted write leaves the old file intact. Existing files are only
replaced with ``overwrite=True``.

Example:
    >>> import tempfile
    >>> folder = Path(tempfile.mkdtemp())
    >>> image = np.full((4, 6, 3), 0.02)
    >>> write_exr(folder / "sky.exr", image, {"atmos:params": "{...}"}).name
    'sky.exr'
    >>> write_png_srgb(folder / "sky.png", image * auto_exposure(image)).name
    'sky.png'
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["write_exr", "write_png_srgb", "write_text_atomic", "write_atomic", "new_file_mode", "encode_srgb", "auto_exposure",
           "OutputExistsError"]


class OutputExistsError(FileExistsError):
    """The output file exists and overwriting was not asked for."""


def _channel_names(n_channels: int) -> list[str]:
    if n_channels == 1:
        return ["Y"]
    if n_channels == 3:
        return ["R", "G", "B"]
    if n_channels == 4:
        return ["R", "G", "B", "A"]
    return [f"C{i:03d}" for i in range(n_channels)]


def _as_hwc(image) -> np.ndarray:
    arr = np.asarray(image)
    if arr.ndim == 2:
        arr = arr[:, :, None]
    if arr.ndim != 3:
        raise ValueError(f"image must be (height, width) or (height, width, channels), got shape {arr.shape}")
    return arr


def write_atomic(path, write, *, overwrite: bool = False) -> Path:
    """Create or replace ``path`` atomically: ``write(tmp_name)`` fills a temporary file beside it.

    The temporary file lives in the destination folder (created if needed) and
    is moved into place with ``os.replace`` only after ``write`` returns, so a
    reader never sees a half-written file and a failed write leaves the old one
    intact (the temporary file is removed). An existing ``path`` is replaced
    only with ``overwrite=True``, else :class:`OutputExistsError`.

    Example:
        >>> import tempfile
        >>> path = write_atomic(Path(tempfile.mkdtemp()) / "notes.txt", lambda name: Path(name).write_text("hello"))
        >>> path.read_text()
        'hello'
    """
    path = Path(path)
    if path.exists() and not overwrite:
        raise OutputExistsError(f"{path} exists")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(tmp_name)
        os.chmod(tmp_name, new_file_mode())  # mkstemp makes 0600; outputs get the usual 0666 & ~umask
        os.replace(tmp_name, path)
    finally:
        if os.path.exists(tmp_name):
            os.unlink(tmp_name)
    return path


def new_file_mode() -> int:
    """The permission bits of a newly created file under the current umask (``0o666 & ~umask``; 0644 for umask 022)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def write_text_atomic(path, text: str, *, overwrite: bool = False) -> Path:
    """Write ``text`` to ``path`` atomically (:func:`write_atomic`; e.g. a JSON sidecar)."""

    def write(name):
        with open(name, "w") as handle:
            handle.write(text)

    return write_atomic(path, write, overwrite=overwrite)


def _write_image_atomic(path, pixels: np.ndarray, dtype_name: str, attributes: dict | None,
                        channel_names: list[str] | None, overwrite: bool) -> Path:
    import OpenImageIO as oiio

    path = Path(path)
    if path.exists() and not overwrite:
        raise OutputExistsError(f"{path} exists")
    fileformat = {".exr": "openexr", ".png": "png"}.get(path.suffix.lower(), "")
    buf = oiio.ImageBuf(np.ascontiguousarray(pixels))
    spec = buf.specmod()
    if channel_names is not None:
        spec.channelnames = tuple(channel_names)
    for name, value in (attributes or {}).items():
        spec.attribute(str(name), value if isinstance(value, (int, float)) else str(value))

    def write(tmp_name):
        if not buf.write(tmp_name, getattr(oiio, dtype_name), fileformat):
            raise OSError(f"could not write {path}: {buf.geterror() or oiio.geterror()}")

    return write_atomic(path, write, overwrite=overwrite)


def write_exr(path, image, attributes: dict | None = None, *, overwrite: bool = False,
              channel_names: list[str] | None = None) -> Path:
    """Write a linear float32 OpenEXR image with string/number header attributes.

    Args:
        path: destination ``.exr`` file.
        image: (height, width[, channels]) linear values (any float dtype).
        attributes: header attributes, e.g. ``{"atmos:model": "..."}``.
        overwrite: replace an existing file (else :class:`OutputExistsError`).
        channel_names: default R,G,B for 3 channels, Y for 1, C000... otherwise.

    Example:
        >>> import tempfile
        >>> write_exr(Path(tempfile.mkdtemp()) / "sky.exr", np.ones((4, 4, 3)), {"Software": "atmos-jax"}).suffix
        '.exr'
    """
    pixels = _as_hwc(image).astype(np.float32)
    names = channel_names or _channel_names(pixels.shape[2])
    return _write_image_atomic(path, pixels, "FLOAT", attributes, names, overwrite)


def encode_srgb(linear) -> np.ndarray:
    """The sRGB transfer function (IEC 61966-2-1) applied to values clipped to [0, 1]."""
    x = np.clip(np.nan_to_num(np.asarray(linear, dtype=np.float64), nan=0.0), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


_LUT_SIZE = 1 << 16


def _quantize16(linear) -> np.ndarray:
    """Linear values in [0, 1] (clipped; NaN -> 0) as 16-bit indices into the sRGB table."""
    x = np.nan_to_num(np.asarray(linear, np.float32), nan=0.0, posinf=1.0, neginf=0.0)
    np.clip(x, 0.0, 1.0, out=x)
    x *= _LUT_SIZE - 1
    x += 0.5
    return x.astype(np.uint16)


def _srgb8_lut() -> np.ndarray:
    """8-bit sRGB codes for 65536 evenly spaced linear values (fine enough below the 8-bit step)."""
    global _SRGB8_LUT
    if _SRGB8_LUT is None:
        _SRGB8_LUT = np.round(encode_srgb(np.linspace(0.0, 1.0, _LUT_SIZE)) * 255.0).astype(np.uint8)
    return _SRGB8_LUT


_SRGB8_LUT = None


def auto_exposure(image, valid=None, percentile: float = 99.0, target: float = 0.8) -> float:
    """Exposure scale mapping the ``percentile`` of the per-pixel channel maximum to ``target``.

    Only finite, positive values (and pixels where ``valid``) count; returns 1.0
    for an all-dark image.
    """
    peak = np.max(_as_hwc(image), axis=2)
    use = np.isfinite(peak) & (peak > 0)
    if valid is not None:
        use &= np.asarray(valid, bool)
    if not use.any():
        return 1.0
    level = float(np.percentile(peak[use].astype(np.float64), percentile))
    return target / level if level > 0 else 1.0


def write_png_srgb(path, linear_image, attributes: dict | None = None, *, overwrite: bool = False) -> Path:
    """Write linear values (already exposed to about [0, 1]) as an 8-bit sRGB PNG.

    One channel is written grey; three or four as RGB(A); other channel counts
    are written as the grey mean of the channels.
    """
    arr = _as_hwc(linear_image)
    if arr.shape[2] not in (1, 3, 4):
        arr = np.mean(arr, axis=2, keepdims=True)
    encoded = _srgb8_lut()[_quantize16(arr)]
    return _write_image_atomic(path, encoded, "UINT8", attributes, None, overwrite)
