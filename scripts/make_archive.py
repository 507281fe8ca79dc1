"""Write a zip of the repository's committed files, for a Colab runtime that cannot clone it.

The archive holds what ``git archive`` takes from a commit (``HEAD`` by default): the code, the
notebooks and the committed runs under results/ that the notebooks' default mode reads. Local
changes that are not committed are not in it. Upload the file when the notebooks' setup cell
asks for it, or put it at the cell's ``DRIVE_ARCHIVE`` path on Google Drive.

    python scripts/make_archive.py                       # dist/dqnlib-repo.zip
    python scripts/make_archive.py --out dqnlib-repo.zip
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
NAME = "dqnlib-repo.zip"  # the name the setup cell looks for


def git(*args: str, cwd: Path) -> str:
    out = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(out.stderr.strip() or f"git {' '.join(args)} failed")
    return out.stdout


def make_archive(out: Path | None = None, ref: str = "HEAD", where: Path = HERE) -> Path:
    """Write the archive of ``ref`` of the checkout holding ``where``; return its path."""
    try:
        root = Path(git("rev-parse", "--show-toplevel", cwd=where).strip())
    except FileNotFoundError:
        raise RuntimeError("git is not installed (it is needed to make the archive)") from None
    except RuntimeError:
        raise RuntimeError(
            f"{where} is not in a git checkout: run this script in a clone of the repository"
        ) from None
    try:
        commit = git("rev-parse", "--short", f"{ref}^{{commit}}", cwd=root).strip()
    except RuntimeError:
        raise RuntimeError(f"no commit {ref!r} in {root}: commit the files first") from None
    out = (Path(out) if out else root / "dist" / NAME).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    changes = [
        line[3:]
        for line in git("status", "--porcelain", cwd=root).splitlines()
        if (root / line[3:]).resolve() != out
    ]
    if changes:
        shown = ", ".join(changes[:5]) + (", ..." if len(changes) > 5 else "")
        print(
            f"warning: {len(changes)} uncommitted change(s) are not in the archive, which holds "
            f"commit {commit} only: {shown}",
            file=sys.stderr,
        )
    git("archive", "--format=zip", "-o", str(out), ref, cwd=root)
    n_files = len(git("ls-tree", "-r", "--name-only", ref, cwd=root).splitlines())
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB, {n_files} files, commit {commit})")
    if out.name != NAME:
        print(f"note: the setup cell looks for {NAME}; rename the file to that before uploading")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, help=f"where to write it (default dist/{NAME})")
    args = parser.parse_args(argv)
    try:
        make_archive(args.out)
    except RuntimeError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
