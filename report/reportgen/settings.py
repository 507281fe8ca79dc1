"""The settings tables: the agent's (DQNConfig fields, with their docstrings as meanings) and
the environment's, one value per setting or the runs where they differ.

>>> show(None), show(True), show(0.5), show(1000), show([(32, 8, 4), (64, 4, 2)])
('none', 'yes', '0.5', '1,000', '(32,8,4), (64,4,2)')
"""

from __future__ import annotations

import ast
import json
import re

from .context import ROOT
from .runs import METHOD_NAMES, Run


def field_docs() -> dict[str, str]:
    """The docstring under each DQNConfig field (config.py), first sentence."""
    src = (ROOT / "dqnlib" / "config.py").read_text()
    tree = ast.parse(src)
    docs: dict[str, str] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ClassDef) and node.name == "DQNConfig":
            body = node.body
            for a, b in zip(body, body[1:], strict=False):
                if isinstance(a, ast.AnnAssign) and isinstance(a.target, ast.Name):
                    if (
                        isinstance(b, ast.Expr)
                        and isinstance(b.value, ast.Constant)
                        and isinstance(b.value.value, str)
                    ):
                        # reST literals (``x``) read as plain words in the table
                        text = " ".join(b.value.value.replace("``", "").split())
                        first = re.split(r"\.\s+(?=[A-Z])", text)[0]
                        docs[a.target.id] = first.rstrip(".") + "."
    return docs


def show(v) -> str:
    """A setting's value as a table cell."""
    if v is None:
        return "none"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, int):
        return f"{v:,}"
    if isinstance(v, list | tuple):
        if v and all(isinstance(x, list | tuple) for x in v):
            return ", ".join("(" + ",".join(map(str, x)) + ")" for x in v)
        return "(" + ", ".join(map(str, v)) + ")"
    return str(v)


def values_txt(values: list[tuple[str, object]]) -> str:
    """'v' if all runs share it, else 'v1 (run a, run b); v2 (run c)'."""
    by: dict[str, list[str]] = {}
    for name, v in values:
        by.setdefault(show(v), []).append(name)
    if len(by) == 1:
        return next(iter(by))

    def who(ns: list[str]) -> str:
        return ", ".join(ns) if len(ns) <= 3 else f"{len(ns)} runs"

    return "; ".join(f"{v} ({who(ns)})" for v, ns in by.items())


SKIP_DQN = {"extra", "double", "dueling", "seed"}


class RunLabel:
    """A run seen under another name (its configuration) by the settings tables."""

    def __init__(self, run: Run, name: str):
        self._run, self.name = run, name

    def __getattr__(self, attr):
        return getattr(self._run, attr)


def hp_table(runs: list[Run], image: bool, label=None, budgets: bool = True) -> dict:
    """Agent settings, one value per setting or the runs (``label(run)``) where they differ;
    ``budgets``: also the step budget and the steps run."""
    if not runs:
        return {"header": [], "rows": []}
    if label is not None:
        runs = [RunLabel(r, label(r)) for r in runs]
    docs = field_docs()
    keys = [k for k in dict.fromkeys(k for r in runs for k in r.dqn) if k not in SKIP_DQN]
    rows = []
    vector = [r for r in runs if len(r.meta.get("obs_shape", [0, 0])) == 1]
    from dqnlib.config import DQNConfig

    # a field added after a run was saved: that run used its default
    defaults = json.loads(json.dumps(DQNConfig().to_dict()))
    for k in keys:
        vals = [(r.name, r.dqn.get(k, defaults.get(k))) for r in runs]
        if k == "conv" and not image:
            continue  # MLP runs have no conv trunk
        if k == "map_conv" and image:
            continue  # the robot's pose + map nets only
        rows.append([k, values_txt(vals), docs.get(k, "")])
    rows.append(["optimizer", "Adam (torch.optim.Adam)", "updates the online net; lr above"])
    rows.append(
        [
            "method flags",
            values_txt([(r.name, METHOD_NAMES[r.method]) for r in runs]),
            "double: eq. 5 target; dueling: eq. 7 head",
        ]
    )
    rows.append(["seed", values_txt([(r.name, r.seed) for r in runs]), "one training run per seed"])
    if budgets:
        rows.append(
            [
                "step budget",
                values_txt([(r.name, r.budget) for r in runs]),
                "agent steps (decisions) per run",
            ]
        )
        # the steps each run got are in the runs tables (one value per run: too long here)
    if vector and not image:
        rows.append(
            [
                "input",
                values_txt([(r.name, r.meta.get("obs_shape")) for r in runs]),
                "observation vector length",
            ]
        )
    return {"header": ["setting", "value (runs where they differ)", "meaning"], "rows": rows}


ENV_DOCS = {
    "continuous": "UseContinuousControl: the Box action env driven through an action set",
    "action_set": "discrete set of [steer, gas, brake] vectors (continuous mode)",
    "randomize": "UseRandomize: random colours every episode (domain_randomize)",
    "same_track": "fixed track seed; none = a new random track every episode",
    "frame_stack": "consecutive decisions' frames stacked as the state",
    "action_repeat": "env frames each decision is held (rewards summed)",
    "grayscale": "frames converted to one grey channel",
    "resize": "frames resized to this square size (pixels)",
    "crop_bar": "indicator bar cropped away",
    "early_stop_patience": "training only: episode cut after this many negative-reward "
    "decisions in a row; none = off",
    "early_stop_grace": "decisions at an episode's start never cut (the zoom-in)",
    "tile_skip_stop": "training only: episode ended (terminal) when the car leaves a tile behind",
    "fast": "byte-identical faster renderer (FastCarRacing)",
    "max_episode_steps": "frames per episode (the env's 1000)",
}


def env_table(runs: list[Run], defaults: dict) -> dict:
    """The env settings of ``runs`` (``defaults`` where a run does not record one)."""
    keys = list(dict.fromkeys([*defaults, *(k for r in runs for k in r.env if k != "name")]))
    rows = []
    for k in keys:
        vals = [(r.name, r.env.get(k, defaults.get(k))) for r in runs]
        if k == "max_episode_steps":
            vals = [(n, v or 1000) for n, v in vals]
        rows.append([k, values_txt(vals), ENV_DOCS.get(k, "")])
    return {"header": ["env setting", "value (runs where they differ)", "meaning"], "rows": rows}
