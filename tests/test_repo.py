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
