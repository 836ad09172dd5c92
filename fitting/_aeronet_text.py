"""The text layout shared by AERONET Version 2 files: four header lines, then rows that start with the date
and time (``dd:mm:yyyy, hh:mm:ss``, UTC)."""

from __future__ import annotations

import pathlib
from datetime import datetime, timezone

from ._errors import InputError
from ._files import read_text_lines

__all__ = ["read_aeronet_lines", "row_time"]


def read_aeronet_lines(path, what: str) -> tuple[pathlib.Path, list]:
    """``(path, lines)`` of an AERONET V2 file (``what``: its kind, for the messages); at least the 4 header lines."""
    p, lines = read_text_lines(path, what)
    if len(lines) < 4:
        raise InputError(f"{what} file {p.name} has {len(lines)} lines, fewer than its 4 header lines",
                         "give a complete AERONET V2 download")
    return p, lines


def row_time(date: str, tm: str, p: pathlib.Path, lineno: int) -> datetime:
    """The UTC time of a row of file ``p`` (line ``lineno``, for the message) from its date and time cells."""
    try:
        return datetime.strptime(f"{date.strip()} {tm.strip()}", "%d:%m:%Y %H:%M:%S").replace(tzinfo=timezone.utc)
    except ValueError:
        raise InputError(f"AERONET file {p.name} line {lineno}: bad date/time {date!r} {tm!r}",
                         "dates must read dd:mm:yyyy and times hh:mm:ss") from None
