"""Batch manifests: a CSV of items, or case folders, -> :class:`ManifestItem` s (``docs/scene-format.md``).

A manifest is a CSV with a header holding at least ``id,kind,data,scene``: ``kind`` is
``image``, ``spectrum`` or ``aeronet``; ``data`` the image, the spectra CSV or the
``.alm``/``.ppl`` file; ``scene`` the scene file (empty for aeronet). Optional columns:
``time`` (an AERONET sequence, ISO UTC; also the time axis of the batch's table) and any
fit option (:data:`OPTION_COLUMNS`, e.g. ``free``, ``ssa``, ``max_pixels``); an empty cell
takes the batch's default. Paths are relative to the manifest's folder.

In place of a manifest, a case folder (one ``scene.json`` and one data file), a folder of
case folders, or a glob of case folders is accepted; the id is the folder's name and the
kind follows the data file's extension.

Problems of the whole manifest (unreadable, a required column missing, an unknown column)
raise one-line :class:`~fitting._errors.InputError` s; problems of one item (a duplicate
id, a missing file, an unknown kind, a bad option value) are kept in its ``error`` and the
other items are still fitted.

Example:
    >>> items = read_manifest("frames.csv")                  # doctest: +SKIP
    >>> [i.id for i in items if i.error is None]             # doctest: +SKIP
"""

from __future__ import annotations

import csv
import dataclasses
import difflib
import glob
import json
import pathlib

from ._errors import InputError
from ._io_raw import MOSAIC_EXTENSIONS, RAW_EXTENSIONS

__all__ = ["ManifestItem", "read_manifest", "manifest_items", "files_named_in_scene", "KINDS", "REQUIRED_COLUMNS", "OPTION_COLUMNS",
           "parse_option"]

KINDS = ("image", "spectrum", "aeronet")
REQUIRED_COLUMNS = ("id", "kind", "data", "scene")
IMAGE_EXTENSIONS = (".exr", ".hdr", ".tif", ".tiff", ".png", ".jpg", ".jpeg") + MOSAIC_EXTENSIONS + RAW_EXTENSIONS
DATA_KINDS = {**{e: "image" for e in IMAGE_EXTENSIONS}, ".csv": "spectrum", ".alm": "aeronet", ".ppl": "aeronet"}


def _ssa(text: str):
    word = text.strip().lower()
    if word in ("free", "aeronet"):
        return word
    value = float(word)
    if not 0.0 < value <= 1.0:
        raise ValueError("outside (0, 1]")
    return value


def _bool(text: str) -> bool:
    word = text.strip().lower()
    if word in ("1", "true", "yes", "y"):
        return True
    if word in ("0", "false", "no", "n"):
        return False
    raise ValueError("not true/false")


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise ValueError("not >= 1")
    return value


def _non_negative(text: str) -> float:
    value = float(text)
    if not value >= 0.0:
        raise ValueError("negative")
    return value


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0.0:
        raise ValueError("not > 0")
    return value


def _sequences(text: str) -> str:
    word = text.strip().lower()
    if word not in ("all", "inversion"):
        raise ValueError("use all or inversion")
    return word


def _direct(text: str) -> str:
    """``auto``, ``none`` or direct-sun files separated by ``;`` (kept as text; paths resolved by the reader)."""
    words = [w.strip() for w in text.split(";") if w.strip()]
    if not words:
        raise ValueError("empty: give auto, none or direct-sun files separated by ;")
    return ";".join(words)


#: fit options a manifest column (or a batch default) may set, with their parsers
OPTION_COLUMNS = {
    "free": str, "ssa": _ssa, "model": str, "multiple_scattering": str, "solver": str, "robust": str,
    "max_pixels": _positive_int, "max_steps": _positive_int, "gains": _bool, "noise": str, "rel_noise": _positive,
    "sun_cone": _non_negative, "mask": str, "sequences": _sequences, "direct": _direct,
}


def parse_option(name: str, text: str):
    """A manifest cell -> the option's value (ValueError with the reason when it does not parse)."""
    return OPTION_COLUMNS[name](text)


@dataclasses.dataclass(frozen=True)
class ManifestItem:
    """One item of a batch.

    Attributes:
        id: unique name (its output folder ``DIR/<id>/``).
        kind: ``image``, ``spectrum`` or ``aeronet``.
        data: the data file; scene: the scene file (None for aeronet without one).
        time: ISO time (AERONET: the sequence to fit) or None.
        options: {option: value} given by the item's own columns (override the batch defaults).
        error: the one-line problem that keeps this item from being fitted, or None.
        line: the manifest line (1 = header), or 0 for case folders.
    """

    id: str
    kind: str
    data: pathlib.Path | None
    scene: pathlib.Path | None
    time: str | None = None
    options: dict = dataclasses.field(default_factory=dict)
    error: str | None = None
    line: int = 0


def _closest(word: str, known) -> str:
    near = difflib.get_close_matches(word, list(known), n=1)
    return f" (did you mean {near[0]!r}?)" if near else ""


def read_manifest(path) -> list[ManifestItem]:
    """The items of a manifest CSV (see the module docstring); InputError for a bad header."""
    path = pathlib.Path(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise InputError(f"cannot read the manifest {path} ({e})", "give a readable CSV file") from None
    rows = [r for r in rows if any(c.strip() for c in r)]
    if not rows:
        raise InputError(f"the manifest {path} is empty", "give a CSV with the header id,kind,data,scene and a row "
                         "per item")
    header = [c.strip() for c in rows[0]]
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise InputError(f"the manifest {path} has no column {', '.join(missing)} (its header: {','.join(header)})",
                         "give the header id,kind,data,scene (then optional time and fit options)")
    known = set(REQUIRED_COLUMNS) | {"time"} | set(OPTION_COLUMNS)
    for c in header:
        if c not in known:
            raise InputError(f"the manifest {path} has an unknown column {c!r}{_closest(c, known)}",
                             f"use id, kind, data, scene, time or the options {', '.join(OPTION_COLUMNS)}")
    dupes = sorted({c for c in header if header.count(c) > 1})
    if dupes:
        raise InputError(f"the manifest {path} repeats the column {', '.join(dupes)}", "give each column once")
    base = path.resolve().parent
    items, seen = [], set()
    for lineno, row in enumerate(rows[1:], start=2):
        cells = {c: (row[i].strip() if i < len(row) else "") for i, c in enumerate(header)}
        if len(row) > len(header) and any(x.strip() for x in row[len(header):]):
            items.append(_bad(cells, lineno, f"line {lineno} has {len(row)} cells for {len(header)} columns",
                              "quote cells that hold commas"))
            continue
        item = _item(cells, lineno, base, seen)
        seen.add(item.id)
        items.append(item)
    return items


def _bad(cells, lineno, problem, fix) -> ManifestItem:
    return ManifestItem(id=cells.get("id") or f"line{lineno}", kind=cells.get("kind", ""), data=None, scene=None,
                        error=f"{problem}; fix: {fix}", line=lineno)


def _item(cells: dict, lineno: int, base: pathlib.Path, seen: set) -> ManifestItem:
    item_id, kind = cells["id"], cells["kind"].lower()
    if not item_id:
        return _bad(cells, lineno, f"line {lineno} has no id", "give every row a unique id")
    if item_id in seen:
        return _bad(dict(cells, id=f"{item_id}#line{lineno}"), lineno,
                    f"the id {item_id!r} (line {lineno}) is given twice", "give every row a unique id")
    if "/" in item_id or "\\" in item_id or item_id in (".", ".."):
        return _bad(cells, lineno, f"the id {item_id!r} is not a folder name", "use an id without slashes")
    if kind not in KINDS:
        return _bad(cells, lineno, f"item {item_id!r}: unknown kind {cells['kind']!r}{_closest(kind, KINDS)}",
                    f"use one of {', '.join(KINDS)}")
    data = base / cells["data"] if cells["data"] else None
    scene = base / cells["scene"] if cells["scene"] else None
    if data is None or not data.is_file():
        return _bad(cells, lineno, f"item {item_id!r}: the data file {cells['data'] or '(empty)'!r} does not exist",
                    "give the path relative to the manifest")
    if kind != "aeronet" and scene is None:
        return _bad(cells, lineno, f"item {item_id!r}: a {kind} needs a scene file", "fill the scene column")
    if scene is not None and not scene.is_file():
        return _bad(cells, lineno, f"item {item_id!r}: the scene file {cells['scene']!r} does not exist",
                    "give the path relative to the manifest")
    options = {}
    for name in OPTION_COLUMNS:
        text = cells.get(name, "")
        if not text:
            continue
        try:
            options[name] = parse_option(name, text)
        except ValueError as e:
            return _bad(cells, lineno, f"item {item_id!r}: {name} {text!r} is not valid ({e})",
                        "see docs/scene-format.md, batch manifests")
    if "mask" in options:
        options["mask"] = str(base / options["mask"])
    if options.get("direct", "auto").lower() not in ("auto", "none"):
        options["direct"] = ";".join(str(base / f) for f in options["direct"].split(";"))
    return ManifestItem(id=item_id, kind=kind, data=data, scene=scene, time=cells.get("time") or None,
                        options=options, line=lineno)


def files_named_in_scene(scene) -> list[pathlib.Path]:
    """Existing files a scene file names (relative to its folder): QE curves, frames, flat fields, masks, ...

    Any string value anywhere in the JSON that names a file counts, so a new file-valued key needs no change
    here. An unreadable scene gives none (the item's own fit reports it)."""
    if scene is None or not pathlib.Path(scene).is_file():
        return []
    try:
        raw = json.loads(pathlib.Path(scene).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    found, stack = [], [raw]
    while stack:
        v = stack.pop()
        if isinstance(v, dict):
            stack.extend(v.values())
        elif isinstance(v, list):
            stack.extend(v)
        elif isinstance(v, str) and 0 < len(v) < 4096:
            p = pathlib.Path(scene).parent / v
            if p.is_file():
                found.append(p)
    return sorted(set(found))


def _case_folder(folder: pathlib.Path) -> ManifestItem:
    scene = folder / "scene.json"
    named = {p.resolve() for p in files_named_in_scene(scene)}  # QE curves, masks, flat fields, frames
    data = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in DATA_KINDS
                  and p.name != "scene.json" and p.resolve() not in named)
    frames = _first_frame(scene)
    if frames is not None:  # an exposure bracket: the item's image is its first frame
        data = [frames]
    if len(data) != 1:
        found = ", ".join(p.name for p in data) or "none"
        return ManifestItem(id=folder.name, kind="", data=None, scene=None, error=f"case folder {folder} needs exactly "
                            f"one data file (found {found}); fix: keep one image, CSV or .alm file in it")
    kind = DATA_KINDS[data[0].suffix.lower()]
    if kind != "aeronet" and not scene.is_file():
        return ManifestItem(id=folder.name, kind=kind, data=data[0], scene=None,
                            error=f"case folder {folder} has no scene.json; fix: add the scene file")
    return ManifestItem(id=folder.name, kind=kind, data=data[0], scene=scene if scene.is_file() else None)


def _first_frame(scene: pathlib.Path):
    """The first frame file of a scene's exposure bracket (``frames``), or None."""
    try:
        frames = json.loads(scene.read_text(encoding="utf-8")).get("frames")
        path = scene.parent / frames[0]["file"]
    except (OSError, ValueError, AttributeError, TypeError, KeyError, IndexError):
        return None
    return path if path.is_file() else None


def manifest_items(source) -> list[ManifestItem]:
    """Items from a manifest CSV, a case folder, a folder of case folders, or a glob of case folders."""
    text = str(source)
    path = pathlib.Path(text)
    if path.is_file():
        return read_manifest(path)
    if path.is_dir():
        if (path / "scene.json").is_file() or any(p.suffix.lower() in (".alm", ".ppl") for p in path.iterdir()):
            folders = [path]
        else:
            folders = sorted(p for p in path.iterdir() if p.is_dir())
    elif any(ch in text for ch in "*?["):
        folders = sorted(pathlib.Path(p) for p in glob.glob(text) if pathlib.Path(p).is_dir())
    else:
        raise InputError(f"the manifest {text} does not exist", "give a manifest CSV, a case folder or a glob of them")
    if not folders:
        raise InputError(f"{text} holds no case folder", "give folders that each hold scene.json and one data file")
    items, seen = [], set()
    for folder in folders:
        item = _case_folder(folder)
        if item.id in seen:
            item = dataclasses.replace(item, id=f"{item.id}#{len(items)}", error=f"the id {item.id!r} (folder {folder}) "
                                       "is given twice; fix: give the case folders distinct names")
        seen.add(item.id)
        items.append(item)
    return items
