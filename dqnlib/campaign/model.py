"""What a parsed spec is: the campaign, its runs, a study's factors, and its test files."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .. import naming


def eval_file(per_kind: int) -> str:
    """The test file of ``per_kind`` CarRacing tracks per colour kind: ``naming.eval_file`` of
    the tracks in all, so eval.json for the brief's 5 + 5 tracks, eval_<2n>.json for n + n.

    >>> eval_file(5), eval_file(50)
    ('eval.json', 'eval_100.json')
    """
    return naming.eval_file(2 * per_kind)


@dataclass(frozen=True)
class RunSpec:
    """One run of a campaign: where it goes and everything that makes it."""

    name: str
    method: str
    mode: str
    seed: int
    dqn: dict[str, Any]
    env: dict[str, Any]  # the env_config saved with the run (has 'name')
    steps: int
    group: str = "main"
    factor: str | None = None  # a study's vary run: its factor and value label
    label: str | None = None
    root: Path | None = None  # where the run dir lives if not the campaign's root (a baseline)


@dataclass(frozen=True)
class Factor:
    """One ``[[vary]]`` entry of a study: the settings of each value, and the baseline's."""

    name: str
    labels: list[str]
    settings: list[dict[str, Any]]  # per value: {"dqn.gamma": 0.95, "steps": ...}
    baseline_label: str
    baseline_setting: dict[str, Any]

    def numeric(self) -> bool:
        """One key whose values (and the baseline's) are all numbers: a numeric x axis."""
        rows = [*self.settings, self.baseline_setting]
        return len(self.baseline_setting) == 1 and all(
            isinstance(v, int | float) and not isinstance(v, bool) for r in rows for v in r.values()
        )


@dataclass
class Campaign:
    """A parsed, validated spec."""

    name: str
    root: Path
    runs: list[RunSpec]
    validation: dict[str, Any] = field(default_factory=dict)
    test_per_kind: list[int] = field(default_factory=lambda: [5])
    test_pairs: int | None = None  # robotnav: held-out start/goal pairs of eval.json
    checkpoint_every: int = 10_000
    n_envs: int = 1  # envs each training steps side by side (``train``'s list of envs)
    spec_path: Path | None = None
    baseline: str | None = None  # the campaign whose dir holds the main (baseline) runs
    factors: list[Factor] = field(default_factory=list)
    closed: dict[str, str] = field(default_factory=dict)  # run name -> why it stopped early

    def run_dir(self, run: RunSpec) -> Path:
        """The run's directory (a reused baseline's lives in its own campaign), a folder of
        that campaign's folder once links are resolved.

        Raises:
            ValueError: it resolves elsewhere (a link to another folder).
        """
        root = run.root if run.root is not None else self.root
        d = root / run.name
        real, top = d.resolve(), root.resolve()
        if real.parent != top:
            raise ValueError(
                f"{d}: run {run.name}'s dir resolves to {real}, outside its campaign folder "
                f"{top}; a run dir must be a folder of its campaign: remove the link"
            )
        return d

    def eval_files(self) -> list[str]:
        """The test evaluation files every finished run has."""
        if self.test_pairs is not None:
            return ["eval.json"]
        return [eval_file(n) for n in self.test_per_kind]

    def trains(self, run: RunSpec) -> bool:
        """False for a baseline run that another campaign trains."""
        return run.root is None
