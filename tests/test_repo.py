"""The repository's promises: CI runs the README's test command; the package imports cleanly."""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Two commands", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```bash\n(.*?)\n```", section, flags=re.S)


def test_ci_runs_the_readme_test_command():
    main_job, test_cmd = readme_commands()
    assert "pytest" in test_cmd and "pytest" not in main_job
    ci = (ROOT / ".ci" / "run").read_text()
    assert test_cmd.strip() in ci


def test_import_does_not_load_display_or_heavy_modules():
    code = (
        "import sys, dqnlib, dqnlib.train, dqnlib.carracing, robotnav_env;"
        "print(sorted(m for m in ('pygame', 'matplotlib', 'cv2', 'stable_baselines3')"
        " if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    # pygame is only needed once a CarRacing env renders; plots are imported on demand.
    assert out.stdout.strip() == "[]", out.stdout


RESULTS_LIMIT = 250 * 10**6
"""The committed results/ stay under ~250 MB (DEVELOPERS.md): weights, logs, configs and
evaluations only, never a replay buffer or a checkpoint."""


def tracked_sizes(root: Path, under: str) -> dict[str, int]:
    """Path -> size in bytes of the files git tracks under ``under`` (HEAD's blobs)."""
    out = subprocess.run(["git", "-C", str(root), "ls-tree", "-r", "-l", "HEAD", "--", under],
                         capture_output=True, text=True, check=True).stdout  # fmt: skip
    sizes = {}
    for line in out.splitlines():
        meta, path = line.split("\t", 1)
        size = meta.split()[3]
        if size != "-":  # a submodule has none
            sizes[path] = int(size)
    return sizes


def test_tracked_sizes_reads_the_blobs_git_stores(tmp_path):
    def git(*args):
        subprocess.run(["git", "-C", str(tmp_path), *args], check=True, capture_output=True)

    git("init", "-q")
    (tmp_path / "results" / "a").mkdir(parents=True)
    (tmp_path / "results" / "a" / "model.pt").write_bytes(b"x" * 1234)
    (tmp_path / "results" / "log.csv").write_text("1,2\n")
    (tmp_path / "results" / "a" / "replay.pt").write_bytes(b"y" * 99)  # never added
    (tmp_path / "other.txt").write_text("elsewhere")
    git("add", "results/a/model.pt", "results/log.csv", "other.txt")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "x")
    assert tracked_sizes(tmp_path, "results") == {"results/a/model.pt": 1234, "results/log.csv": 4}


def test_committed_results_stay_under_the_limit():
    try:
        sizes = tracked_sizes(ROOT, "results")
    except (OSError, subprocess.CalledProcessError):
        import pytest

        pytest.skip("not a git checkout")
    total = sum(sizes.values())
    largest = sorted(sizes, key=sizes.get, reverse=True)[:5]
    assert total < RESULTS_LIMIT, (
        f"results/ holds {total / 1e6:.1f} MB in git, over {RESULTS_LIMIT / 1e6:.0f} MB; the "
        f"largest: {[(p, sizes[p]) for p in largest]}"
    )
    # a run's replay files and checkpoint (GBs for CarRacing) stay local
    heavy = [p for p in sizes if any(x.startswith(("replay", "checkpoint")) for x in Path(p).parts)]
    assert not heavy, heavy
