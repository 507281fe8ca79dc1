"""The notebooks' Colab setup cell: in sync with scripts/colab_setup.py, a no-op inside the
repository, and a working fetch + install plan when the package is missing: from an archive
made by scripts/make_archive.py (of a small scratch repository), a clone (of a local bare clone
of this repository instead of GitHub), or an upload (a stand-in for Colab's), with a clear error
when there is none. pip commands are recorded, not run."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))

import colab_setup as cs  # noqa: E402

PLACEHOLDER = "https://github.com/your-user/dqnlib.git"
NOT_INSTALLED = "dqnlib_not_installed_here"  # the probe: a package name nothing provides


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
    src = cs.cell_source()
    assert src.endswith(cs.CALL)
    exec(compile(src.removesuffix(cs.CALL), "setup-cell", "exec"), ns)  # the cell's own text
    msg = ns["colab_setup"](ns["REPO_URL"], drive_archive=ns["DRIVE_ARCHIVE"], run=calls.append)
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

    msg = cs.colab_setup(str(bare_clone), probe=NOT_INSTALLED, run=run)
    repo = (content / "dqnlib-repo").resolve()
    assert f"from a clone of {bare_clone}" in msg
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
    msg = cs.colab_setup(str(bare_clone), probe=NOT_INSTALLED, run=run)
    assert [c[0] for c in done] == [sys.executable, sys.executable]
    assert "already in dqnlib-repo/" in msg


def _git(*args, cwd):
    ident = ["-c", "user.name=Test", "-c", "user.email=test@example.com"]
    subprocess.run(["git", *ident, *args], cwd=cwd, check=True, capture_output=True)


@pytest.fixture
def scratch_archive(tmp_path):
    """dqnlib-repo.zip made by scripts/make_archive.py in a small repository with a fake dqnlib
    package and a committed run; an uncommitted file is left out (with a warning)."""
    src = tmp_path / "scratch"
    for rel, text in {
        "pyproject.toml": '[project]\nname = "dqnlib"\n',
        "dqnlib/__init__.py": "",
        "notebooks/README.md": "notebooks\n",
        "results/run/eval.json": "{}\n",
        "scripts/make_archive.py": (ROOT / "scripts" / "make_archive.py").read_text(),
    }.items():
        (src / rel).parent.mkdir(parents=True, exist_ok=True)
        (src / rel).write_text(text)
    _git("init", "-q", cwd=src)
    _git("add", ".", cwd=src)
    _git("commit", "-q", "-m", "scratch", cwd=src)
    (src / "uncommitted.txt").write_text("not in the archive\n")
    out = tmp_path / "made" / "dqnlib-repo.zip"
    res = subprocess.run(
        [sys.executable, "scripts/make_archive.py", "--out", str(out)],
        cwd=src,
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0, res.stderr
    assert f"wrote {out.resolve()}" in res.stdout and " MB, 5 files, commit " in res.stdout
    assert "uncommitted" in res.stderr and "uncommitted.txt" in res.stderr
    return out


@pytest.fixture
def content(tmp_path, monkeypatch):
    """A fresh working folder outside any checkout, as Colab's /content."""
    folder = tmp_path / "content"
    folder.mkdir()
    monkeypatch.chdir(folder)
    monkeypatch.setattr(sys, "path", list(sys.path))
    monkeypatch.delenv("COLAB_RELEASE_TAG", raising=False)
    return folder


def _assert_installed(repo, done):
    assert (repo / "dqnlib" / "__init__.py").is_file()
    assert (repo / "results" / "run" / "eval.json").is_file()
    assert not (repo / "uncommitted.txt").exists()
    assert Path.cwd().resolve() == repo / "notebooks"
    assert sys.path[0] == str(repo)
    swig, project = (c for c in done if c[0] != "git")
    assert swig[-1] == "swig" and project[-2:] == ["-e", str(repo)]


def _cell_function():
    """colab_setup as the cell defines it, in a namespace holding nothing else (as a fresh
    kernel): an import the function forgets fails here."""
    ns: dict = {}
    exec(compile(cs.cell_source().removesuffix(cs.CALL), "setup-cell", "exec"), ns)
    return ns["colab_setup"]


def _no_upload():
    raise AssertionError("no upload expected")


@pytest.mark.parametrize("where", ["working folder", "drive"])
def test_cell_unpacks_the_archive(where, scratch_archive, content, tmp_path):
    drive = None
    if where == "working folder":
        (content / "dqnlib-repo.zip").write_bytes(scratch_archive.read_bytes())
    else:
        drive = tmp_path / "drive" / "MyDrive" / "dqnlib-repo.zip"
        drive.parent.mkdir(parents=True)
        drive.write_bytes(scratch_archive.read_bytes())
    done = []
    msg = _cell_function()(
        PLACEHOLDER,
        probe=NOT_INSTALLED,
        drive_archive=str(tmp_path / "no-drive.zip") if drive is None else str(drive),
        run=done.append,
        upload=_no_upload,
    )
    assert "set up from the archive" in msg and "clone" not in msg
    _assert_installed((content / "dqnlib-repo").resolve(), done)
    assert not any(c[0] == "git" for c in done)  # the placeholder URL is not cloned


def test_failed_clone_falls_through_to_the_upload(scratch_archive, content, tmp_path):
    missing = str(tmp_path / "no-such-repo.git")
    done, asked = [], []

    def run(cmd):
        done.append(cmd)
        if cmd[0] == "git":  # really try, and fail
            subprocess.run(cmd, check=True, capture_output=True)

    def upload():  # Colab's files.upload() returns {name: bytes}
        asked.append(True)
        return {"dqnlib-repo.zip": scratch_archive.read_bytes()}

    msg = cs.colab_setup(missing, probe=NOT_INSTALLED, run=run, upload=upload)
    assert asked == [True]
    assert f"clone of {missing} failed" in msg and "set up from the uploaded archive" in msg
    assert done[0][:2] == ["git", "clone"]
    _assert_installed((content / "dqnlib-repo").resolve(), done)


def test_with_no_source_the_error_names_the_three_ways(content, tmp_path):
    done = []
    with pytest.raises(RuntimeError) as err:
        cs.colab_setup(
            PLACEHOLDER,
            probe=NOT_INSTALLED,
            drive_archive=str(tmp_path / "drive" / "dqnlib-repo.zip"),
            run=done.append,
        )
    text = str(err.value)
    assert "python scripts/make_archive.py" in text and "dqnlib-repo.zip" in text
    assert "upload" in text and "REPO_URL" in text
    assert done == [] and not (content / "dqnlib-repo").exists()


def test_make_archive_outside_a_checkout_says_so(tmp_path):
    lone = tmp_path / "lone" / "scripts"
    lone.mkdir(parents=True)
    (lone / "make_archive.py").write_text((ROOT / "scripts" / "make_archive.py").read_text())
    env = {**os.environ, "GIT_CEILING_DIRECTORIES": str(tmp_path)}
    res = subprocess.run(
        [sys.executable, "scripts/make_archive.py"],
        cwd=lone.parent,
        capture_output=True,
        text=True,
        env=env,
    )
    assert res.returncode == 1 and "not in a git checkout" in res.stderr
