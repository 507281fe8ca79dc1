"""The notebooks' Colab setup cell: in sync with scripts/colab_setup.py, a no-op inside the
repository, and a working clone + install plan when the package is missing (cloned from a local
bare clone of this repository instead of GitHub; pip commands are recorded, not run)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))

import colab_setup as cs  # noqa: E402


def test_each_notebook_has_one_current_setup_cell():
    for path in cs.notebooks():
        nb = nbformat.read(path, as_version=4)
        idx = cs.setup_cells(nb)
        assert len(idx) == 1, path.name
        assert nb.cells[idx[0]].source == cs.cell_source(), (
            f"{path.name}: setup cell stale; run python scripts/colab_setup.py"
        )
        params = [i for i, c in enumerate(nb.cells) if "parameters" in c.metadata.get("tags", [])]
        assert idx[0] < params[0], "the setup cell must run before the parameters cell"
    assert "YOUR-USER" not in cs.cell_source()
    assert cs.repo_url().startswith("https://")


def test_cell_does_nothing_inside_the_repository(monkeypatch):
    monkeypatch.chdir(ROOT / "notebooks")
    calls = []
    ns: dict = {}
    src = cs.cell_source().replace("print(colab_setup(REPO_URL))", "")
    exec(compile(src, "setup-cell", "exec"), ns)  # the cell's own text
    msg = ns["colab_setup"](ns["REPO_URL"], run=calls.append)
    assert calls == [] and "nothing to set up" in msg
    assert Path.cwd() == ROOT / "notebooks"


@pytest.fixture
def bare_clone(tmp_path):
    bare = tmp_path / "origin.git"
    subprocess.run(["git", "clone", "--bare", "-q", str(ROOT), str(bare)], check=True)
    return bare


def test_cell_clones_and_installs_when_the_package_is_missing(tmp_path, bare_clone, monkeypatch):
    content = tmp_path / "content"  # Colab's working folder
    content.mkdir()
    monkeypatch.chdir(content)
    monkeypatch.setattr(sys, "path", list(sys.path))
    done = []

    def run(cmd):
        done.append(cmd)
        if cmd[0] == "git":  # really clone, from the local bare repository
            subprocess.run(cmd, check=True, capture_output=True)

    msg = cs.colab_setup(str(bare_clone), probe="dqnlib_not_installed_here", run=run)
    repo = (content / "dqnlib-repo").resolve()
    assert "cloned" in msg
    assert (repo / "pyproject.toml").is_file() and (repo / "dqnlib" / "__init__.py").is_file()
    assert Path.cwd().resolve() == repo / "notebooks"
    assert sys.path[0] == str(repo)
    git, swig, project = done
    assert git[:2] == ["git", "clone"] and git[-2:] == [str(bare_clone), str(repo)]
    assert swig[-1] == "swig" and project[-2:] == ["-e", str(repo)]
    assert all(c[:3] == [sys.executable, "-m", "pip"] for c in (swig, project))

    # Running the cell again (same kernel) does not clone twice.
    monkeypatch.chdir(content)
    done.clear()
    cs.colab_setup(str(bare_clone), probe="dqnlib_not_installed_here", run=run)
    assert [c[0] for c in done] == [sys.executable, sys.executable]
