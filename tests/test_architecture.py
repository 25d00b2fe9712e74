"""docs/architecture.md's module map is drawn from the code: one line per module of
``src/vsvio``, its text the first sentence of the module's docstring.

``python tests/test_architecture.py`` rewrites the map after a module is added, moved or
re-described; the test fails until it is.
"""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "src" / "vsvio"
DOC = REPO / "docs" / "architecture.md"
BEGIN, END = "<!-- module map: begin -->", "<!-- module map: end -->"
WIDTH = 30  # the column where the descriptions start


def summary(path: Path) -> str:
    """The first sentence of a module's docstring, on one line (read with ast: no import)."""
    doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
    text = " ".join(doc.split("\n\n", 1)[0].split())
    match = re.match(r"(.+?[.:;])(\s|$)", text)
    return (match.group(1) if match else text).rstrip(".:;")


def module_map() -> str:
    """Every package and module of ``src/vsvio``, indented by depth, with its summary."""
    lines = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE)
        if "__pycache__" in rel.parts:
            continue
        depth = len(rel.parts) - 1
        if path.name == "__init__.py":
            if depth == 0:
                continue
            name, depth = f"{rel.parts[-2]}/", depth - 1
        else:
            name = path.name
        text = summary(path)
        lines.append(f"{'  ' * (depth + 1)}{name}".ljust(WIDTH) + (f" {text}" if text else ""))
    return "src/vsvio/\n" + "\n".join(lines) + "\n"


def documented_map() -> str:
    text = DOC.read_text(encoding="utf-8")
    block = text.split(BEGIN, 1)[1].split(END, 1)[0]
    return block.strip().removeprefix("```").removesuffix("```").strip("\n") + "\n"


def write_map() -> None:
    text = DOC.read_text(encoding="utf-8")
    head, rest = text.split(BEGIN, 1)
    tail = rest.split(END, 1)[1]
    DOC.write_text(f"{head}{BEGIN}\n```\n{module_map()}```\n{END}{tail}", encoding="utf-8")


def test_the_module_map_lists_every_module_as_its_docstring_says():
    assert documented_map() == module_map(), "run: python tests/test_architecture.py"


def test_every_module_has_a_docstring_for_the_map():
    missing = [str(p.relative_to(PACKAGE)) for p in PACKAGE.rglob("*.py")
               if p.name != "__init__.py" and not summary(p)]  # fmt: skip
    assert not missing, missing


def test_the_map_check_can_fail():
    assert "engine/" in module_map() and "source.py" in module_map()
    assert module_map() != module_map().replace("source.py", "sauce.py")


if __name__ == "__main__":
    write_map()
    sys.exit(0)
