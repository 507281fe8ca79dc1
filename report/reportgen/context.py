"""Where the report reads its inputs and writes its outputs: one immutable Context, passed to
every function that touches the disk, so that a test points a whole build at a temporary
tree by building a Context there.

>>> ctx = Context(root=Path("/repo"))
>>> ctx.results, ctx.figures
(PosixPath('/repo/results'), PosixPath('/repo/report/figures'))
>>> ctx.spec("part1_900")
PosixPath('/repo/experiments/part1_900.toml')
>>> Context(root=Path("/repo"), report=Path("/copy")).figures
PosixPath('/copy/figures')
"""

from __future__ import annotations

import subprocess
from dataclasses import dataclass, replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
"""The repository this package lives in (report/reportgen/ -> ..)."""


@dataclass(frozen=True)
class Context:
    """The paths of one build; each one left out defaults to its place under ``root``.

    ``results``: the runs (results/); ``report``: the template, data.json and report.pdf;
    ``figures``: where the figures are written and read; ``readme``: the README whose generated
    blocks are rewritten; ``experiments``: the campaign specs; ``bench``: the benchmark records
    (bench/results/). ``committed_only``: ``results`` is an export of git's index (committed),
    whose runs are all tracked."""

    root: Path = ROOT
    results: Path | None = None
    report: Path | None = None
    figures: Path | None = None
    readme: Path | None = None
    experiments: Path | None = None
    bench: Path | None = None
    committed_only: bool = False

    def __post_init__(self) -> None:
        report = self.report or self.root / "report"
        defaults = {
            "results": self.root / "results",
            "report": report,
            "figures": report / "figures",
            "readme": self.root / "README.md",
            "experiments": self.root / "experiments",
            "bench": self.root / "bench" / "results",
        }
        for name, default in defaults.items():
            if getattr(self, name) is None:
                object.__setattr__(self, name, default)

    def spec(self, campaign: str) -> Path:
        """The campaign spec experiments/<campaign>.toml."""
        return self.experiments / f"{campaign}.toml"

    @property
    def snapshot(self) -> Path:
        """Where committed() exports git's index (build/ is ignored)."""
        return self.root / "build" / "committed"

    def committed(self) -> Context:
        """``--committed``: this context with results/ as git's index holds it, from a fresh
        export of its tracked files under build/committed/ (``git checkout-index``). A run not
        in git does not show; a committed run that goes on training in this checkout (a resumed
        partial run) shows its committed state, not the work tree's, so a README built from it
        matches a clean clone."""
        import shutil

        snap = self.snapshot
        shutil.rmtree(snap, ignore_errors=True)
        files = subprocess.run(["git", "ls-files", "-z", "--", "results"], cwd=self.root,
                               capture_output=True, check=True).stdout  # fmt: skip
        subprocess.run(["git", "checkout-index", "-z", "--stdin", f"--prefix={snap}/"],
                       input=files, cwd=self.root, capture_output=True, check=True)  # fmt: skip
        return replace(self, results=snap / "results", committed_only=True)

    def tracked(self, paths: list[Path]) -> set[Path]:
        """The resolved ``paths`` that git tracks (with ``committed_only``: those that exist,
        since the export holds git's files only)."""
        if self.committed_only:
            return {p.resolve() for p in paths if p.exists()}
        out = subprocess.run(
            ["git", "ls-files", "-z", "--", *map(str, paths)],
            cwd=self.root,
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        return {(self.root / p).resolve() for p in out.split("\0") if p}
