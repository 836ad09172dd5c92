"""Regenerate the module tables at the end of docs/architecture.md from the source.

Each table lies between ``<!-- module-table:begin PACKAGE -->`` and ``<!-- module-table:end PACKAGE -->``;
a row is a module (or ``cli/`` subpackage file) and the first line of its docstring. Run from the
repository root:

    python docs/make_module_tables.py          # rewrite docs/architecture.md
    python docs/make_module_tables.py --check  # exit 1 when the tables are stale
"""

from __future__ import annotations

import ast
import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "architecture.md"
PACKAGES = ("atmos_jax", "fitting")


def _first_line(path: pathlib.Path) -> str:
    doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
    line = " ".join(doc.strip().split("\n\n")[0].split())
    return line.replace("|", "\\|") or "(no docstring)"


def table(package: str) -> str:
    rows = ["| module | what it is (first docstring line) |", "|---|---|"]
    base = ROOT / package
    for path in sorted(base.rglob("*.py")):
        rel = path.relative_to(base).as_posix()
        if "/data/" in f"/{rel}" or rel.startswith("data/"):
            continue
        rows.append(f"| `{rel}` | {_first_line(path)} |")
    return "\n".join(rows)


def regenerate(text: str) -> str:
    for package in PACKAGES:
        pattern = re.compile(rf"(<!-- module-table:begin {package} -->\n).*?(<!-- module-table:end {package} -->)",
                             re.S)
        text = pattern.sub(lambda m: m.group(1) + table(package) + "\n" + m.group(2), text)
    return text


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    old = DOC.read_text(encoding="utf-8")
    new = regenerate(old)
    if "--check" in argv:
        if new != old:
            print("docs/architecture.md: module tables are stale; run python docs/make_module_tables.py")
            return 1
        return 0
    DOC.write_text(new, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
