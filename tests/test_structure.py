"""The code's shape: no import cycle, size limits, one home for each job, and comments that
explain the code rather than the history of its making."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("dqnlib", "robotnav_env")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def project_modules() -> dict[str, Path]:
    return {module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def imports_of(name: str, path: Path, known: set[str]) -> set[str]:
    """The project modules ``name`` imports anywhere in its file (function-level included)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            # `from pkg import sub` imports the submodule pkg.sub where there is one
            targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in known else mod for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in known:  # `import dqnlib.runs.files as f` -> dqnlib.runs.files
                t = t.rpartition(".")[0]
            if t and t != name:
                found.add(t)
    return found


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out)


def test_cycle_finder_finds_a_known_cycle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert import_cycles(graph) == [["a", "b", "c"]]
    assert import_cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle_counting_function_level_imports():
    """A parent package importing its own submodules (re-exports) is not a cycle; any other loop
    is: it hides which module depends on which, function-level imports included."""
    mods = project_modules()
    known = set(mods)
    graph = {}
    for name, path in mods.items():
        deps = imports_of(name, path, known)
        # a submodule's implicit import of its parent packages is not counted: Python runs the
        # parent's __init__ first, so re-exports there never make a real loop
        graph[name] = {d for d in deps if not (path.name == "__init__.py" and d.startswith(name))}
        graph[name] = {d for d in graph[name] if not name.startswith(d + ".")}
    assert import_cycles(graph) == []


def test_code_sizes_stay_under_their_limits():
    out = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "check_sizes.py")],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stdout


def test_size_check_counts_a_function_body_without_its_docstring(tmp_path):
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        import check_sizes
    finally:
        sys.path.pop(0)
    src = 'def f():\n    """Doc\n    more."""\n    a = 1\n    b = 2\n    return a + b\n'
    node = ast.parse(src).body[0]
    assert check_sizes.body_lines(node) == 3
    (tmp_path / "dqnlib").mkdir()
    (tmp_path / "robotnav_env").mkdir()
    body = "".join(f"    x{i} = {i}\n" for i in range(81))
    (tmp_path / "dqnlib" / "big.py").write_text(f"def g():\n{body}")
    assert check_sizes.breaches(tmp_path) == ["dqnlib/big.py:1: g() body is 81 lines (at most 80)"]


def project_text(*dirs: str, suffix: str = ".py") -> dict[str, str]:
    return {
        p.relative_to(ROOT).as_posix(): p.read_text(encoding="utf-8")
        for d in dirs
        for p in sorted((ROOT / d).rglob(f"*{suffix}"))
    }


def hits(pattern: str, *dirs: str) -> list[str]:
    rx = re.compile(pattern)
    return [
        f"{name}:{i}: {line.strip()}"
        for name, text in project_text(*dirs).items()
        for i, line in enumerate(text.splitlines(), 1)
        if rx.search(line)
    ]


def test_comments_do_not_narrate_the_history_of_the_code():
    assert hits(r"[Ss]ession [0-9]+|[Ii]ssue [0-9]+", "dqnlib", "robotnav_env") == []


def test_run_names_are_taken_apart_only_by_the_naming_module():
    assert hits(r'rpartition\("-s"\)', "dqnlib", "report") == []


def test_q_networks_are_built_in_one_place():
    found = {h.split(":", 1)[0] for h in hits(r"(?<![.\w])build_qnet\(", "dqnlib", "report")}
    assert found <= {"dqnlib/networks.py", "dqnlib/config.py"}, found


def test_one_wilson_interval():
    assert len(hits(r"def wilson\b", "dqnlib", "report")) == 1


def test_no_source_file_is_ignored_by_git():
    """A package file that .gitignore hides would be missing from every clone."""
    files = [p.relative_to(ROOT).as_posix() for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")]
    files = [f for f in files if "__pycache__" not in f]
    out = subprocess.run(
        ["git", "check-ignore", "--no-index", *files], cwd=ROOT, capture_output=True, text=True
    )
    assert out.stdout.split() == [], out.stdout
