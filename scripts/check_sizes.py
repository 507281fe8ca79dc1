"""Keep the packages easy to read: file and function sizes under fixed limits.

    python scripts/check_sizes.py      # prints each breach, exits 1 if there is one

Limits: no ``.py`` file in ``dqnlib/`` over 600 lines, ``robotnav_env/env.py`` at most 800,
and no function body in ``dqnlib/`` or ``robotnav_env/`` over 80 lines. A body is counted
from its first statement after the docstring to its last line, so documentation is free.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("dqnlib", "robotnav_env")
FILE_LIMITS = {"dqnlib": 600, "robotnav_env/env.py": 800}
BODY_LIMIT = 80


def body_lines(node: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    """Lines of a function's body, its docstring left out."""
    body = node.body
    if (
        body
        and isinstance(body[0], ast.Expr)
        and isinstance(body[0].value, ast.Constant)
        and isinstance(body[0].value.value, str)
    ):
        body = body[1:]
    if not body:
        return 0
    return body[-1].end_lineno - body[0].lineno + 1


def file_limit(rel: str) -> int | None:
    """The line limit for a file (its own entry first, then its package's), or None."""
    if rel in FILE_LIMITS:
        return FILE_LIMITS[rel]
    return FILE_LIMITS.get(rel.split("/", 1)[0])


def breaches(root: Path = ROOT) -> list[str]:
    """Every size breach under ``root``'s packages, one line each."""
    found = []
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            rel = path.relative_to(root).as_posix()
            text = path.read_text(encoding="utf-8")
            limit = file_limit(rel)
            n = len(text.splitlines())
            if limit is not None and n > limit:
                found.append(f"{rel}: {n} lines (at most {limit})")
            for node in ast.walk(ast.parse(text, filename=rel)):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    size = body_lines(node)
                    if size > BODY_LIMIT:
                        found.append(
                            f"{rel}:{node.lineno}: {node.name}() body is {size} lines "
                            f"(at most {BODY_LIMIT})"
                        )
    return found


def main() -> int:
    found = breaches()
    for line in found:
        print(line)
    if found:
        print(f"{len(found)} size limit(s) exceeded", file=sys.stderr)
        return 1
    print("sizes ok")
    return 0


if __name__ == "__main__":
    sys.exit(main())
