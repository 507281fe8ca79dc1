"""The notebooks' setup cell: in Colab, get and install the project; in Jupyter inside the
repository, nothing.

The cell is generated from this file: the function below (standard library only, since nothing
of the project can be imported before it has run), the Google Drive path of the repository
archive (``DRIVE_ARCHIVE``) and the repository URL, read from the one place it is set,
``[project.urls] Repository`` in ``pyproject.toml``. The archive is made in a checkout by
``python scripts/make_archive.py``.

    python scripts/colab_setup.py            # write the setup cell into every notebook
    python scripts/colab_setup.py --check    # exit 1 if a notebook's setup cell is stale
"""

from __future__ import annotations

import inspect
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TAG = "colab-setup"
DRIVE_ARCHIVE = "/content/drive/MyDrive/dqnlib-repo.zip"


def colab_setup(
    repo_url,
    repo_dir="dqnlib-repo",
    probe="dqnlib",
    archive="dqnlib-repo.zip",
    drive_archive=None,
    run=None,
    upload=None,
):
    """Make ``import dqnlib`` work and move to the repository's notebooks/ folder.

    Does nothing when the package imports and the working folder is inside its repository
    (Jupyter in a checkout). Otherwise the repository goes into ``repo_dir``, taken from the
    first source that works:

    1. an archive made by ``python scripts/make_archive.py``: ``archive`` in the working folder,
       or ``drive_archive`` (a path on a mounted Google Drive) if that file exists;
    2. ``git clone repo_url``, when the URL is set and is not the ``your-user`` placeholder;
    3. in Colab, an upload of that archive (the cell shows an upload button).

    Then it installs what is missing (swig for box2d, then the project itself, which pulls in
    pymunk and Gymnasium), changes to its notebooks/ folder and puts it on ``sys.path`` (an
    editable install is only seen by a new kernel). Run again, it reuses ``repo_dir``.
    ``run`` executes one command (a list) and ``upload`` stands for Colab's
    ``files.upload()`` (returns ``{file name: bytes}``); tests replace both.
    """
    import importlib.util
    import os
    import shutil
    import subprocess
    import sys
    import zipfile
    from pathlib import Path

    if run is None:

        def run(cmd):  # no credential prompt: a URL that needs one fails instead
            subprocess.run(cmd, check=True, env={**os.environ, "GIT_TERMINAL_PROMPT": "0"})

    here = Path.cwd().resolve()
    spec = importlib.util.find_spec(probe)
    for folder in [here, *here.parents]:
        if (folder / "pyproject.toml").is_file() and (folder / probe).is_dir():
            if spec is None:  # a checkout without `pip install -e .`
                sys.path.insert(0, str(folder))
            return "inside the repository: nothing to set up"
    repo = Path(repo_dir).resolve()
    if spec is not None and spec.origin:  # installed, e.g. Colab after a restart
        installed = Path(spec.origin).resolve().parent.parent
        if (installed / "notebooks").is_dir():
            os.chdir(installed / "notebooks")
            return f"{probe} is installed: working folder set to {installed.name}/notebooks"

    def unpack(zip_path):
        """Extract the archive into repo_dir; its files may sit in one top folder."""
        tmp = repo.with_name(repo.name + ".unpacking")
        shutil.rmtree(tmp, ignore_errors=True)
        try:
            with zipfile.ZipFile(zip_path) as zf:
                zf.extractall(tmp)
        except zipfile.BadZipFile as e:
            raise RuntimeError(f"{zip_path} is not a zip archive ({e})") from None
        top = tmp
        entries = list(tmp.iterdir())
        if not (tmp / "pyproject.toml").is_file() and len(entries) == 1 and entries[0].is_dir():
            top = entries[0]  # e.g. GitHub's "Download ZIP": <repo>-main/...
        if not (top / "pyproject.toml").is_file():
            shutil.rmtree(tmp, ignore_errors=True)
            raise RuntimeError(
                f"{zip_path} holds no pyproject.toml: not the archive made by "
                "python scripts/make_archive.py"
            )
        if repo.is_dir():
            repo.rmdir()  # empty (checked before)
        top.rename(repo)
        shutil.rmtree(tmp, ignore_errors=True)

    notes = []
    if (repo / "pyproject.toml").is_file():
        source = f"the repository already in {repo.name}/"
    else:
        if repo.exists() and (not repo.is_dir() or any(repo.iterdir())):
            raise RuntimeError(f"{repo} exists but is not the repository: move it away and rerun")
        source = None
        for candidate in (archive, drive_archive):
            if candidate and Path(candidate).is_file():
                print(f"unpacking {candidate} into {repo.name}/ ...")
                unpack(Path(candidate))
                source = f"the archive {candidate}"
                break
        url_set = bool(repo_url) and "your-user" not in repo_url.lower()
        if source is None and url_set:
            print(f"cloning {repo_url} into {repo.name}/ ...")
            try:
                run(["git", "clone", "--depth", "1", repo_url, str(repo)])
                source = f"a clone of {repo_url}"
            except (subprocess.CalledProcessError, OSError) as e:
                shutil.rmtree(repo, ignore_errors=True)
                notes.append(f"clone of {repo_url} failed ({e})")
                print(f"{notes[-1]}; trying the next source")
        in_colab = "google.colab" in sys.modules or "COLAB_RELEASE_TAG" in os.environ
        if source is None and (upload is not None or in_colab):
            if upload is None:
                from google.colab import files

                upload = files.upload
            print(f"upload {archive} (made in a checkout by: python scripts/make_archive.py)")
            uploaded = upload() or {}
            zips = [name for name in uploaded if name.lower().endswith(".zip")]
            if zips:
                path = Path(zips[0])
                if not path.is_file():  # Colab writes it to the working folder; a test may not
                    path.write_bytes(uploaded[zips[0]])
                unpack(path)
                source = f"the uploaded archive {path.name}"
            else:
                notes.append("no .zip file was uploaded")
        if source is None:
            where = f"{archive} in {here}" + (f" or {drive_archive}" if drive_archive else "")
            raise RuntimeError(
                "cannot get the dqnlib repository"
                + (f" ({'; '.join(notes)})" if notes else "")
                + ". Do one of these and rerun this cell:\n"
                "  1. in a checkout, run `python scripts/make_archive.py` and put the "
                f"dqnlib-repo.zip it writes at {where};\n"
                "  2. in Colab, upload that archive when this cell asks for it;\n"
                "  3. set REPO_URL to a URL git can clone the repository from."
            )
    pip = [sys.executable, "-m", "pip", "install", "-q"]
    run([*pip, "swig"])  # box2d-py (CarRacing) builds from source with swig
    run([*pip, "-e", str(repo)])  # the project and what it needs that is missing
    os.chdir(repo / "notebooks")
    if str(repo) not in sys.path:
        sys.path.insert(0, str(repo))
    done = f"set up from {source}: installed {repo.name}/, working folder {repo.name}/notebooks"
    return "; ".join([*notes, done])


def repo_url() -> str:
    """``[project.urls] Repository`` from pyproject.toml."""
    text = (ROOT / "pyproject.toml").read_text()
    section = text.split("[project.urls]", 1)[1].split("\n[", 1)[0]
    m = re.search(r'^Repository\s*=\s*"([^"]+)"', section, flags=re.M)
    if not m:
        raise ValueError("pyproject.toml has no [project.urls] Repository")
    return m.group(1)


CALL = "print(colab_setup(REPO_URL, drive_archive=DRIVE_ARCHIVE))"


def cell_source(url: str | None = None) -> str:
    url = url or repo_url()
    return (
        "# Colab: get and install the project. Jupyter inside the repository: nothing to do.\n"
        "# Generated by scripts/colab_setup.py. Sources, first that works: dqnlib-repo.zip (made\n"
        "# by `python scripts/make_archive.py`) in the working folder or at DRIVE_ARCHIVE, a git\n"
        "# clone of REPO_URL, then (Colab) an upload of that archive.\n"
        "# REPO_URL: from pyproject.toml [project.urls]; skipped while it is a placeholder.\n"
        f"REPO_URL = {url!r}\n"
        "# DRIVE_ARCHIVE is used if it exists; mount Drive first to use it:\n"
        "# from google.colab import drive; drive.mount('/content/drive')\n"
        f"DRIVE_ARCHIVE = {DRIVE_ARCHIVE!r}\n\n\n" + inspect.getsource(colab_setup) + "\n\n" + CALL
    )


def notebooks() -> list[Path]:
    return sorted((ROOT / "notebooks").glob("*.ipynb"))


def setup_cells(nb) -> list[int]:
    return [i for i, c in enumerate(nb.cells) if TAG in c.get("metadata", {}).get("tags", [])]


def main(argv: list[str]) -> int:
    import nbformat

    check = "--check" in argv
    stale = []
    for path in notebooks():
        nb = nbformat.read(path, as_version=4)
        idx = setup_cells(nb)
        if len(idx) != 1:
            print(f"{path.name}: expected one cell tagged {TAG!r}, found {len(idx)}")
            stale.append(path)
            continue
        cell = nb.cells[idx[0]]
        if cell.source != cell_source():
            stale.append(path)
            if not check:
                cell.source = cell_source()
                cell.outputs = []
                cell.execution_count = None
                nbformat.write(nb, str(path))
                print(f"{path.name}: setup cell rewritten")
    if check and stale:
        print("stale setup cells:", ", ".join(p.name for p in stale))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
