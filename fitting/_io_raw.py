"""Raw sensor data: camera RAW files (rawpy / LibRaw) and Bayer mosaics in PNG/TIFF/NPY/MAT, binned 2x2.

Conventions (every value here is in the sensor's own orientation and units):

* **Orientation.** Rows and columns as the sensor reads them out (rawpy's ``raw_image_visible``,
  the array as stored): no EXIF rotation or flip is applied, so the camera model must be
  calibrated on the raw frame.
* **Values.** Digital numbers (DN) as stored; the black level is subtracted per 2x2 cell position
  and the result divided by ``white_level - black`` of its channel: 0 = black, 1 = clipping. No
  white balance, no tone curve, no colour matrix (the model's camera response maps the sky to
  these raw channels).
* **Binning, not demosaicking.** Each 2x2 CFA cell becomes one pixel: R, the mean of the two G
  samples, B. The binned image is ``(H // 2, W // 2)``; binned pixel ``(i, j)`` covers sensor pixels
  ``2i .. 2i+1, 2j .. 2j+1``, so in continuous coordinates (edges at integers) a sensor position
  ``x`` is ``x / 2`` in the binned frame (the R and B samples sit a quarter binned pixel off
  the binned pixel's centre: a sub-pixel colour shift, no interpolation error).
* **Saturation** per channel: a binned pixel is saturated when any of its raw samples of a channel
  reaches that channel's white level (rawpy's ``camera_white_level_per_channel`` when LibRaw knows
  it, else ``white_level``; for arrays the scene's ``color.white_level`` or the integer type's
  maximum).

:func:`read_raw_mosaic` and :func:`read_mosaic_array` return a :class:`RawMosaic`;
:func:`bin_mosaic` bins it. Every failure is one :class:`InputError` line.
"""

from __future__ import annotations

import dataclasses
import pathlib

import numpy as np

from ._errors import InputError
from ._files import existing_file

__all__ = ["RawMosaic", "BinnedMosaic", "read_raw_mosaic", "read_mosaic_array", "bin_mosaic", "mosaic_shape",
           "RAW_EXTENSIONS", "MOSAIC_EXTENSIONS", "cfa_colors"]

#: camera RAW files read through rawpy (LibRaw); any LibRaw format with a 2x2 Bayer CFA works
RAW_EXTENSIONS = (".dng", ".cr2", ".cr3", ".crw", ".nef", ".nrw", ".arw", ".srf", ".sr2", ".orf", ".rw2", ".raf",
                  ".pef", ".srw", ".3fr", ".iiq", ".rwl", ".erf", ".mos", ".kdc", ".dcr", ".mrw")
#: raw Bayer mosaics stored as one-channel images or arrays (need ``color.cfa``)
MOSAIC_EXTENSIONS = (".png", ".tif", ".tiff", ".npy", ".mat")
_CHANNEL = {"R": 0, "G": 1, "B": 2}
_INT_MAX = {"uint8": 255, "uint16": 65535, "uint32": 2**32 - 1, "int16": 32767, "int32": 2**31 - 1}


def cfa_colors(pattern: str) -> np.ndarray:
    """(2, 2) channel indices (0 R, 1 G, 2 B) of a CFA pattern name such as ``"RGGB"`` (reading order)."""
    return np.array([_CHANNEL[c] for c in pattern.upper()], int).reshape(2, 2)


@dataclasses.dataclass(frozen=True)
class RawMosaic:
    """One raw Bayer frame, as stored.

    Attributes:
        values: (H, W) DN (integer or float), sensor orientation.
        colors: (2, 2) channel index (0 R, 1 G, 2 B) of each position of the 2x2 cell.
        black_level: (2, 2) DN per cell position.
        white_level: (3,) DN per channel (R, G, B).
        facts: JSON-able record of where each value came from (for result.json).
    """

    values: np.ndarray
    colors: np.ndarray
    black_level: np.ndarray
    white_level: np.ndarray
    facts: dict


@dataclasses.dataclass(frozen=True)
class BinnedMosaic:
    """A 2x2-binned frame: ``rgb`` (H/2, W/2, 3) float64 in units of full scale (0 black, 1 clipping),
    ``saturated`` (H/2, W/2, 3) per channel, and the sensor's (H, W)."""

    rgb: np.ndarray
    saturated: np.ndarray
    sensor_shape: tuple[int, int]


def _rawpy():
    try:
        import rawpy
    except ImportError:
        raise InputError("reading camera RAW files needs rawpy (LibRaw)",
                         "pip install 'atmos-jax[raw]' (or pip install rawpy)") from None
    return rawpy


def _open_raw(p: pathlib.Path):
    rawpy = _rawpy()
    try:
        return rawpy.imread(str(p))
    except Exception as e:  # noqa: BLE001 - LibRaw raises several types for bad files
        msg = " ".join(str(e).split()) or type(e).__name__
        raise InputError(f"cannot read RAW file {p.name}: {msg}",
                         "check that the file is a complete camera RAW file (copy it again from the card)") from None


def _timestamp(value) -> float | None:
    """LibRaw's capture time as Unix seconds (rawpy gives a datetime, older versions a number); None if unset."""
    if hasattr(value, "year") and value.year <= 1970:  # LibRaw's "unset" is the epoch
        return None
    t = value.timestamp() if hasattr(value, "timestamp") else float(value or 0.0)
    return t if t > 0 else None


def read_raw_mosaic(path) -> tuple[RawMosaic, dict]:
    """A camera RAW file's visible Bayer mosaic with LibRaw's black and white levels, and its metadata.

    Returns ``(RawMosaic, metadata)``; metadata holds ``exposure_s``, ``iso``, ``f_number`` (None where
    LibRaw reports 0) and ``timestamp`` (Unix seconds, camera clock).
    Raises InputError for an unreadable file or a sensor without a 2x2 Bayer CFA (X-Trans, Foveon, linear DNG).
    """
    p = existing_file(path, "RAW file")
    with _open_raw(p) as raw:
        desc = raw.color_desc.decode("ascii", "replace")
        colors_idx = raw.raw_colors_visible
        if raw.raw_pattern is None or np.asarray(raw.raw_pattern).shape != (2, 2) or colors_idx.ndim != 2:
            raise InputError(f"RAW file {p.name} is not a 2x2 Bayer mosaic (pattern "
                             f"{None if raw.raw_pattern is None else np.asarray(raw.raw_pattern).shape})",
                             "convert it to a linear 3-channel TIFF/EXR (e.g. dcraw -4 -T -o 0) and fit that")
        cell = np.asarray(colors_idx[:2, :2])
        letters = np.array([[desc[i] for i in row] for row in cell])
        if set(letters.ravel()) != {"R", "G", "B"}:
            raise InputError(f"RAW file {p.name} has the colour filters {desc!r}, not R, G, B",
                             "only RGB Bayer sensors are supported")
        colors = np.vectorize(_CHANNEL.get)(letters).astype(int)
        values = np.array(raw.raw_image_visible, copy=True)
        black_ch = np.asarray(raw.black_level_per_channel, float)
        black = black_ch[cell]
        white_ch = raw.camera_white_level_per_channel
        white_all = float(raw.white_level)
        white = np.full(3, white_all)
        source = "white_level"
        if white_ch is not None and len(white_ch) >= 4 and min(white_ch) > 0:
            white = np.full(3, np.inf)
            for (a, b), c in np.ndenumerate(colors):  # the lower level of a channel's two positions (G, G2)
                white[c] = min(white[c], float(white_ch[cell[a, b]]))
            source = "camera_white_level_per_channel"
        other = raw.other
        meta = {"exposure_s": float(other.shutter_speed) or None, "iso": float(other.iso_speed) or None,
                "f_number": float(other.aperture) or None, "timestamp": _timestamp(other.timestamp)}
    facts = {"reader": "rawpy (LibRaw)", "cfa": "".join(letters.ravel()), "black_level_dn": black.ravel().tolist(),
             "black_level_source": "LibRaw black_level_per_channel", "white_level_dn": white.tolist(),
             "white_level_source": f"LibRaw {source}", "sensor_shape": list(values.shape), "metadata": meta}
    return RawMosaic(values, colors, black, white, facts), meta


def _mat_array(p: pathlib.Path, key: str | None) -> np.ndarray:
    try:
        import scipy.io
    except ImportError:
        raise InputError(f"reading the MAT file {p.name} needs scipy",
                         "pip install 'atmos-jax[raw]' (or save the mosaic as .npy / 16-bit PNG)") from None

    try:
        data = scipy.io.loadmat(str(p))
    except Exception as e:  # noqa: BLE001 - scipy raises several types (and NotImplementedError for v7.3)
        raise InputError(f"cannot read MAT file {p.name}: {' '.join(str(e).split())}",
                         "save it as a MATLAB v5 .mat (or as .npy / 16-bit PNG)") from None
    arrays = {k: v for k, v in data.items() if not k.startswith("__") and isinstance(v, np.ndarray)
              and v.ndim == 2 and v.dtype.kind in "uif"}
    if key is not None:
        if key not in arrays:
            raise InputError(f"MAT file {p.name} has no 2-D numeric array {key!r} (it has: "
                             f"{', '.join(sorted(arrays)) or 'none'})", "give color.mat_key of the mosaic")
        return arrays[key]
    if len(arrays) != 1:
        raise InputError(f"MAT file {p.name} holds {len(arrays)} 2-D arrays ({', '.join(sorted(arrays))})",
                         'name the mosaic with color.mat_key, e.g. "mat_key": "img_array"')
    return next(iter(arrays.values()))


def _image_array(p: pathlib.Path) -> np.ndarray:
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(p))
    if inp is None:
        raise InputError(f"cannot read mosaic {p.name}: {' '.join(oiio.geterror().split()) or 'unknown error'}",
                         "check that the file is a complete, valid image")
    try:
        spec = inp.spec()
        arr = inp.read_image(0, 0, 0, spec.nchannels, oiio.UNKNOWN)
    finally:
        inp.close()
    if arr is None:
        raise InputError(f"cannot decode mosaic {p.name}", "the file is corrupt or truncated; re-export it")
    arr = np.asarray(arr)
    if arr.ndim == 3 and arr.shape[2] > 1:
        raise InputError(f"mosaic {p.name} has {arr.shape[2]} channels; a raw Bayer mosaic has one",
                         "save the raw sensor values as a one-channel (grey) image, or drop color.cfa for RGB files")
    return arr.reshape(arr.shape[0], arr.shape[1])


def read_mosaic_array(path, cfa: str, black_level=None, white_level=None, mat_key=None) -> RawMosaic:
    """A Bayer mosaic stored as a one-channel PNG/TIFF, a ``.npy`` array or a ``.mat`` array.

    Args:
        path: the file; cfa: pattern name (``RGGB`` ...); black_level: None (0) or 4 DN values per cell
            position in reading order; white_level: DN (None: the integer type's maximum; required for
            float arrays); mat_key: the array's name in a ``.mat`` file (None: its only 2-D array).
    """
    p = existing_file(path, "mosaic")
    ext = p.suffix.lower()
    if ext not in MOSAIC_EXTENSIONS:
        raise InputError(f"mosaic {p.name} has the unsupported extension {ext or '(none)'!r}",
                         f"store it as one of {', '.join(MOSAIC_EXTENSIONS)}")
    if ext == ".npy":
        try:
            values = np.load(p, allow_pickle=False)
        except (ValueError, OSError) as e:
            raise InputError(f"cannot read mosaic {p.name}: {' '.join(str(e).split())}",
                             "save it with numpy.save (a plain numeric array)") from None
    elif ext == ".mat":
        values = _mat_array(p, mat_key)
    else:
        values = _image_array(p)
    if values.ndim != 2 or values.dtype.kind not in "uif":
        raise InputError(f"mosaic {p.name} is a {values.ndim}-D {values.dtype} array, not a 2-D numeric one",
                         "store the raw sensor values as one (H, W) array")
    if min(values.shape) < 2:
        raise InputError(f"mosaic {p.name} is {values.shape[1]}x{values.shape[0]}", "give at least a 2x2 mosaic")
    dtype = str(values.dtype)
    if white_level is None:
        if dtype not in _INT_MAX:
            raise InputError(f"mosaic {p.name} stores {dtype} values and the scene gives no color.white_level",
                             "add the sensor's clipping level in stored units, e.g. \"white_level\": 4095")
        white_level, white_src = float(_INT_MAX[dtype]), f"{dtype} maximum (no color.white_level)"
    else:
        white_src = "scene color.white_level"
    black = np.zeros((2, 2)) if black_level is None else np.asarray(black_level, float).reshape(2, 2)
    colors = cfa_colors(cfa)
    facts = {"reader": f"{ext[1:]} mosaic", "cfa": cfa.upper(), "black_level_dn": black.ravel().tolist(),
             "black_level_source": "scene color.black_level" if black_level is not None else "0 (no color.black_level)",
             "white_level_dn": [float(white_level)] * 3, "white_level_source": white_src,
             "sensor_shape": list(values.shape), "dtype": dtype}
    return RawMosaic(values, colors, black, np.full(3, float(white_level)), facts)


def bin_mosaic(mosaic: RawMosaic) -> BinnedMosaic:
    """2x2 binning: per cell R, mean(G, G), B, black-subtracted and divided by ``white - black`` (float64).

    An odd last row or column is dropped. ``saturated[..., c]`` is True where any raw sample of channel
    ``c`` in the cell is at or above that channel's white level.
    """
    v = mosaic.values
    h2, w2 = v.shape[0] // 2, v.shape[1] // 2
    sums = [None, None, None]  # per channel, contiguous (h2, w2) float64: one pass per CFA position
    sat = [None, None, None]
    count = np.zeros(3)
    black_sum = np.zeros(3)
    for (a, b), c in np.ndenumerate(mosaic.colors):
        s = v[a:2 * h2:2, b:2 * w2:2]
        clipped = s >= mosaic.white_level[c]
        sat[c] = clipped if sat[c] is None else (sat[c] | clipped)
        sums[c] = s.astype(np.float64) if sums[c] is None else np.add(sums[c], s, out=sums[c])
        count[c] += 1
        black_sum[c] += mosaic.black_level[a, b]
    if not np.all(count > 0):
        raise InputError(f"the CFA cell {mosaic.facts.get('cfa')} lacks a colour", "give a Bayer pattern with R, G and B")
    scale = 1.0 / (count * (mosaic.white_level - black_sum / count))
    offset = black_sum * scale  # (sum - black_sum) / (count (white - black_mean))
    rgb = np.empty((h2, w2, 3))
    for c in range(3):
        np.multiply(sums[c], scale[c], out=rgb[..., c])
        rgb[..., c] -= offset[c]
    sat = np.stack(sat, axis=2)
    return BinnedMosaic(rgb, sat, (int(v.shape[0]), int(v.shape[1])))


def mosaic_shape(path, mat_key=None) -> tuple[int, int]:
    """(height, width) of a RAW file's visible sensor area or of a stored mosaic, without binning."""
    p = existing_file(path, "image")
    ext = p.suffix.lower()
    if ext in RAW_EXTENSIONS:
        with _open_raw(p) as raw:
            return int(raw.sizes.height), int(raw.sizes.width)
    if ext == ".npy":
        try:
            return tuple(int(n) for n in np.load(p, mmap_mode="r", allow_pickle=False).shape[:2])
        except (ValueError, OSError) as e:
            raise InputError(f"cannot read {p.name}: {' '.join(str(e).split())}", "save it with numpy.save") from None
    if ext == ".mat":
        return tuple(int(n) for n in _mat_array(p, mat_key).shape[:2])
    return tuple(int(n) for n in _image_array(p).shape[:2])
