"""A campaign: many training runs described by one spec file, run idempotently.

``python -m dqnlib campaign experiments/part1_matrix.toml`` trains every run of the spec into
``results/<part>/<campaign>/<run>/``, validates during training, evaluates at the end, and can be
re-run at any time: finished runs are skipped, a run cut off half-way resumes from its
checkpoint, a trained run without its evaluation gets evaluated. A summary table prints what is
done, running (another process holds its lock) and left.

A spec (TOML or JSON) holds the shared settings and the grid::

    name = "part1"                  # results/carracing/part1/
    env = "carracing"
    steps = 125_000                 # budget per run, in agent steps
    methods = ["dqn", "double", "dueling", "double_dueling"]
    seeds = [0, 1, 2]
    [dqn]                           # DQNConfig fields shared by every run
    lr = 2e-4
    [env_settings]                  # make_carracing settings shared by every run (training)
    early_stop_patience = 25
    [modes.discrete]                # one env variant per mode
    continuous = false
    [modes.continuous]
    continuous = true
    action_set = "basic5"
    [validation]                    # greedy episodes on fixed validation tracks
    every = 12_500
    tracks = 5
    [test]                          # after training, on test tracks (never seen before)
    per_kind = [5, 50]              # eval.json (the brief's 10) and eval_100.json
    [[extra]]                       # more runs: a name, its method/mode/seeds, overrides
    name = "randomized"
    methods = ["double_dueling"]
    modes = ["continuous"]
    env_settings = { randomize = true }

Runs are named by their settings, ``<method>-<mode>-s<seed>`` (extras prefix their name), never
by a counter, so a rerun finds its directory. They go seed by seed: all cells of seed 0 first,
so a campaign cut short still covers every cell.
"""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .config import PRESETS, DQNConfig, preset

SPEC_KEYS = {"name", "env", "steps", "methods", "seeds", "dqn", "env_settings", "modes",
             "validation", "test", "extra", "part", "checkpoint_every", "description"}  # fmt: skip
EXTRA_KEYS = {"name", "methods", "modes", "seeds", "dqn", "env_settings", "steps"}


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


@dataclass
class Campaign:
    """A parsed, validated spec."""

    name: str
    root: Path
    runs: list[RunSpec]
    validation: dict[str, Any] = field(default_factory=dict)
    test_per_kind: list[int] = field(default_factory=lambda: [5])
    checkpoint_every: int = 10_000
    spec_path: Path | None = None


def _load(path: Path) -> dict[str, Any]:
    if not path.exists():
        raise FileNotFoundError(f"campaign spec {path} does not exist")
    text = path.read_text()
    if path.suffix == ".json":
        try:
            return json.loads(text)
        except json.JSONDecodeError as e:
            raise ValueError(f"{path}: not valid JSON ({e})") from None
    if path.suffix != ".toml":
        raise ValueError(f"{path}: a campaign spec is a .toml or .json file")
    try:
        import tomllib
    except ImportError:  # Python 3.10
        try:
            import tomli as tomllib
        except ImportError:
            raise ValueError(
                f"{path}: reading TOML on Python 3.10 needs `pip install tomli`"
            ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path}: not valid TOML ({e})") from None


def _int_list(spec: dict, key: str, where: str) -> list[int]:
    v = spec.get(key)
    if not (isinstance(v, list) and v and all(isinstance(x, int) and x >= 0 for x in v)):
        raise ValueError(f"{where}: {key}={v!r} must be a non-empty list of integers >= 0")
    return v


def parse_spec(path: str | Path, results: str | Path = "results") -> Campaign:
    """Read and check a spec; every run's DQNConfig and env settings are validated here, so a
    typo fails before hours of training, naming the key and what is allowed."""
    path = Path(path)
    spec = _load(path)
    where = str(path)
    unknown = sorted(set(spec) - SPEC_KEYS)
    if unknown:
        raise ValueError(f"{where}: unknown keys {unknown}; allowed: {sorted(SPEC_KEYS)}")
    name = spec.get("name")
    if not (isinstance(name, str) and name.replace("_", "").replace("-", "").isalnum()):
        raise ValueError(f"{where}: name={name!r} must be a word (letters, digits, - and _)")
    env_name = spec.get("env", "carracing")
    steps = spec.get("steps")
    if not (isinstance(steps, int) and steps >= 1):
        raise ValueError(f"{where}: steps={steps!r} must be an integer >= 1 (agent steps)")
    modes = spec.get("modes", {"default": {}})
    if not (isinstance(modes, dict) and modes and all(isinstance(m, dict) for m in modes.values())):
        raise ValueError(f"{where}: modes must be a table of tables, e.g. [modes.discrete]")
    shared_dqn = dict(spec.get("dqn", {}))
    shared_env = dict(spec.get("env_settings", {}))
    groups = [{"name": None, **{k: spec[k] for k in ("methods", "seeds") if k in spec}}]
    for i, extra in enumerate(spec.get("extra", [])):
        bad = sorted(set(extra) - EXTRA_KEYS)
        if bad or "name" not in extra:
            raise ValueError(
                f"{where}: extra[{i}] needs a 'name' and only {sorted(EXTRA_KEYS)}; got {bad}"
            )
        groups.append(extra)
    runs: list[RunSpec] = []
    for g in groups:
        gwhere = where if g["name"] is None else f"{where} extra {g['name']!r}"
        methods = g.get("methods", spec.get("methods"))
        if not (isinstance(methods, list) and methods):
            raise ValueError(f"{gwhere}: methods must be a non-empty list of {list(PRESETS)}")
        for m in methods:
            if m not in PRESETS:
                raise ValueError(f"{gwhere}: unknown method {m!r}; valid: {list(PRESETS)}")
        seeds = _int_list({"seeds": g.get("seeds", spec.get("seeds"))}, "seeds", gwhere)
        mode_names = g.get("modes", list(modes))
        for m in mode_names:
            if m not in modes:
                raise ValueError(f"{gwhere}: unknown mode {m!r}; the spec has {list(modes)}")
        g_steps = g.get("steps", steps)
        for seed in seeds:
            for mode in mode_names:
                for method in methods:
                    dqn = {**shared_dqn, **g.get("dqn", {}), "seed": seed}
                    env = {
                        "name": env_name,
                        **shared_env,
                        **modes[mode],
                        **g.get("env_settings", {}),
                    }
                    run_name = f"{method}-{mode}-s{seed}"
                    if g["name"] is not None:
                        run_name = f"{g['name']}-{run_name}"
                    try:
                        preset(method, **dqn)
                    except (TypeError, ValueError) as e:
                        raise ValueError(f"{gwhere}, run {run_name}: {e}") from None
                    runs.append(RunSpec(run_name, method, mode, seed, dqn, env, g_steps,
                                        g["name"] or "main"))  # fmt: skip
    names = [r.name for r in runs]
    if len(set(names)) != len(names):
        raise ValueError(f"{where}: two runs share a name; give each extra its own name")
    per_kind = spec.get("test", {}).get("per_kind", [5])
    if isinstance(per_kind, int):
        per_kind = [per_kind]
    _int_list({"per_kind": per_kind}, "per_kind", f"{where} [test]")
    part = spec.get("part", "carracing" if env_name == "carracing" else env_name)
    return Campaign(
        name=name,
        root=Path(results) / part / name,
        runs=runs,
        validation=dict(spec.get("validation", {})),
        test_per_kind=per_kind,
        checkpoint_every=int(spec.get("checkpoint_every", 10_000)),
        spec_path=path,
    )


# ---------------------------------------------------------------------------- state of a run
def eval_file(per_kind: int) -> str:
    """eval.json for the brief's 5 + 5 tracks; eval_<2n>.json for n + n."""
    return "eval.json" if per_kind == 5 else f"eval_{2 * per_kind}.json"


def run_state(campaign: Campaign, run: RunSpec) -> tuple[str, str]:
    """('done' | 'evaluate' | 'running' | 'resume' | 'new', detail) for one run."""
    from .runs import load_json, run_dir_is_locked

    d = campaign.root / run.name
    cfg_path = d / "config.json"
    if not cfg_path.exists():
        return "new", ""
    if run_dir_is_locked(d):
        return "running", "another process holds its lock"
    try:
        meta = load_json(cfg_path)
    except (OSError, ValueError):
        return "resume", "config.json unreadable"
    if meta.get("completed") and meta.get("steps_done", 0) >= run.steps:
        missing = [f for f in map(eval_file, campaign.test_per_kind) if not (d / f).exists()]
        if missing:
            return "evaluate", f"missing {', '.join(missing)}"
        return "done", f"{meta.get('steps_done', '?')} steps"
    steps = meta.get("steps_done")
    return "resume", f"stopped at step {steps} ({meta.get('stop_reason', 'killed')})"


def summary(campaign: Campaign) -> str:
    """A table of the runs and their state, and a count per state."""
    rows = [(r.name, *run_state(campaign, r)) for r in campaign.runs]
    width = max(len(r[0]) for r in rows)
    lines = [f"campaign {campaign.name}: {len(rows)} runs under {campaign.root}"]
    lines += [f"  {n:<{width}}  {s:<8}  {d}" for n, s, d in rows]
    counts: dict[str, int] = {}
    for _, s, _ in rows:
        counts[s] = counts.get(s, 0) + 1
    lines.append("  " + ", ".join(f"{k}: {v}" for k, v in sorted(counts.items())))
    return "\n".join(lines)


# ---------------------------------------------------------------------------- running
def _validation(campaign: Campaign, run: RunSpec, gamma: float):
    from .evaluate import Validation, validation_seeds

    v = campaign.validation
    if not v:
        return None
    every, tracks = v.get("every", 10_000), v.get("tracks", 5)
    env_cfg = {k: x for k, x in run.env.items() if k != "name"}
    if run.env["name"] == "carracing":
        from .carracing import eval_env_config, make_carracing

        cfg = eval_env_config(env_cfg, randomize=bool(env_cfg.get("randomize", False)))
        return Validation(lambda: make_carracing(**cfg), validation_seeds(tracks), every, gamma)
    from .envs import make_env

    return Validation(lambda: make_env(run.env), validation_seeds(tracks), every, gamma)


def evaluate_run(campaign: Campaign, run: RunSpec, log=print) -> None:
    """The test evaluations of a trained run (its 'best' policy, chosen by validation)."""
    from .evaluate import eval_seeds, evaluate
    from .runs import load_json, load_policy, save_json

    d = campaign.root / run.name
    meta = load_json(d / "config.json")
    policy = load_policy(d, "best")
    offset = 0
    for n in campaign.test_per_kind:
        out = d / eval_file(n)
        if not out.exists():
            log(f"{run.name}: test evaluation on {n} + {n} tracks -> {out.name}")
            if run.env["name"] == "carracing":
                from .carracing import evaluate_carracing

                cfg = {k: v for k, v in run.env.items() if k != "name"}
                res = evaluate_carracing(policy, cfg, n_per_kind=n, seed_offset=offset)
            else:
                from .envs import make_env

                res = evaluate(policy, lambda: make_env(run.env), eval_seeds(2 * n, offset))
            chosen = "validation" if campaign.validation else "rolling training mean"
            res |= {
                "policy": "best",
                "chosen_by": chosen,
                "completed": bool(meta.get("completed")),
                "steps_done": meta.get("steps_done"),
                "total_steps": meta.get("total_steps"),
            }
            save_json(out, res)
        # The 10-scenario seeds (offset 0) and the larger set's seeds never overlap.
        offset += 2 * n


def train_run(campaign: Campaign, run: RunSpec, progress: bool = False, log=print) -> str:
    """Train (or resume) one run to its budget; returns the stop reason."""
    from .envs import make_env
    from .train import train

    d = campaign.root / run.name
    cfg = preset(run.method, **run.dqn)
    resume = (d / "config.json").exists()
    for n in campaign.test_per_kind:  # evaluations of an earlier, shorter budget are stale
        (d / eval_file(n)).unlink(missing_ok=True)
    env = make_env(run.env)
    try:
        res = train(
            env,
            cfg,
            run.steps,
            d,
            resume=resume,
            env_config=run.env,
            checkpoint_every=campaign.checkpoint_every,
            progress=progress,
            validation=_validation(campaign, run, cfg.gamma),
            log=lambda m: log(f"{run.name}: {m}"),
        )
    finally:
        env.close()
    return res.stop_reason


def run_campaign(
    campaign: Campaign,
    *,
    only: list[str] | None = None,
    jobs: int = 1,
    progress: bool = False,
    log=print,
) -> int:
    """Bring every run of the campaign to 'done'; returns 0, or 1 if a run was interrupted."""
    runs = campaign.runs
    if only:
        unknown = sorted(set(only) - {r.name for r in runs})
        if unknown:
            raise ValueError(f"unknown runs {unknown}; the campaign has {[r.name for r in runs]}")
        runs = [r for r in runs if r.name in only]
    campaign.root.mkdir(parents=True, exist_ok=True)
    if campaign.spec_path is not None:  # a frozen copy of the spec beside the runs
        (campaign.root / f"spec{campaign.spec_path.suffix}").write_text(
            campaign.spec_path.read_text()
        )
    log(summary(campaign))
    if jobs > 1:
        return _run_parallel(campaign, runs, jobs, log)
    for run in runs:
        state, detail = run_state(campaign, run)
        if state in ("done", "running"):
            continue
        if state in ("new", "resume"):
            log(f"{run.name}: {'start' if state == 'new' else 'resume: ' + detail}")
            reason = train_run(campaign, run, progress=progress, log=log)
            if reason == "interrupted":
                log(f"{run.name}: interrupted; rerun the same command to continue")
                return 1
            if run_state(campaign, run)[0] != "evaluate":
                log(f"{run.name}: stopped before its budget ({reason}); it will resume")
                continue
        evaluate_run(campaign, run, log=log)
        log(f"{run.name}: done")
    log(summary(campaign))
    return 0


def _run_parallel(campaign: Campaign, runs: list[RunSpec], jobs: int, log) -> int:
    """One subprocess per run (``--only NAME``), at most ``jobs`` at a time."""
    from concurrent.futures import ThreadPoolExecutor

    spec = str(campaign.spec_path)
    todo = [r for r in runs if run_state(campaign, r)[0] not in ("done", "running")]

    def one(run: RunSpec) -> int:
        cmd = [sys.executable, "-m", "dqnlib", "campaign", spec, "--only", run.name,
               "--results", str(campaign.root.parents[1])]  # fmt: skip
        return subprocess.run(cmd, check=False).returncode

    with ThreadPoolExecutor(max_workers=jobs) as pool:
        codes = list(pool.map(one, todo))
    log(summary(campaign))
    return int(any(codes))


def check_config(run: RunSpec) -> DQNConfig:
    """The run's DQNConfig (raises a clear error if the spec's values are not allowed)."""
    return preset(run.method, **run.dqn)
