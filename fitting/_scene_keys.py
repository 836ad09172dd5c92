"""Scene-file key checking shared by the scene parsers: every key known or a ``_`` comment."""

from __future__ import annotations

from ._errors import InputError

__all__ = ["refuse_unknown_keys"]


def refuse_unknown_keys(block: dict, known, where: str) -> dict:
    """The ``_``-prefixed keys of ``block`` (comments, kept unread); InputError naming the first unknown key.

    A misspelt key would otherwise be ignored silently (``"masks"`` for ``"mask"``), so every key
    is either known or a comment starting with ``_``; the error suggests the nearest known name.

    Example:
        >>> refuse_unknown_keys({"mask": "m.png", "_note": "cloudy"}, {"mask"}, "scene")
        {'_note': 'cloudy'}
    """
    import difflib

    comments = {}
    for key, value in block.items():
        if str(key).startswith("_"):
            comments[key] = value
        elif key not in known:
            near = difflib.get_close_matches(str(key), sorted(known), n=1, cutoff=0.5)
            hint = f"did you mean {near[0]!r}? " if near else ""
            raise InputError(f"{where}: unknown key {key!r}",
                             f"{hint}known keys: {', '.join(sorted(known))}; prefix a comment with '_' "
                             "(e.g. \"_note\") to keep it unread")
    return comments
