"""Public functions and classes of src/gaitspan without a docstring, read with ast (nothing is imported).

    python notes/probes/docstring_count.py [--src src/gaitspan] [--list]

Public: a module-level function or class, or a method of a public class, whose name has no leading underscore
(dunder methods such as ``__init__`` and ``__call__`` are not counted, nor are functions nested in functions).
A class counts once for itself; its public methods count each. Properties count as methods. Prints the total,
the undocumented count and share, the count per package, and with --list every undocumented name as
``module:line qualified.name``.
"""

from __future__ import annotations

import argparse
import ast
import sys
from collections import Counter
from pathlib import Path


def public_defs(src: Path):
    """(module, line, qualified name, has docstring) of every public function, class and public method."""
    for path in sorted(src.rglob("*.py")):
        module = ".".join(path.relative_to(src.parent).with_suffix("").parts)
        tree = ast.parse(path.read_text(), str(path))
        for node in tree.body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and not node.name.startswith("_"):
                yield module, node.lineno, node.name, ast.get_docstring(node) is not None
                if isinstance(node, ast.ClassDef):
                    for item in node.body:
                        if isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef)) and not item.name.startswith("_"):
                            yield module, item.lineno, f"{node.name}.{item.name}", ast.get_docstring(item) is not None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--src", type=Path, default=Path(__file__).resolve().parents[2] / "src" / "gaitspan")
    parser.add_argument("--list", action="store_true", help="print every undocumented name")
    args = parser.parse_args(argv)
    defs = list(public_defs(args.src))
    missing = [d for d in defs if not d[3]]
    print(f"{len(defs)} public functions, classes and methods; {len(missing)} without a docstring "
          f"({len(missing) / max(len(defs), 1):.0%})")
    per_package = Counter(m.split(".")[1] if m.count(".") > 1 else "(top level)" for m, *_ in missing)
    totals = Counter(m.split(".")[1] if m.count(".") > 1 else "(top level)" for m, *_ in defs)
    for package in sorted(totals):
        print(f"  {package:12s} {per_package[package]:4d} of {totals[package]:4d}")
    if args.list:
        for module, line, name, _ in missing:
            print(f"{module}:{line} {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
