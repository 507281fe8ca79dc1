"""Command line: ``python -m dqnlib train | eval | plot | campaign`` drive the same functions as
the notebooks.

Examples::

    python -m dqnlib train --env carracing --method double_dueling --steps 60000 \\
        --run-dir runs/ddqn --env-set early_stop_patience=25 --stop-at 600
    python -m dqnlib train --run-dir runs/ddqn --resume --steps 80000
    python -m dqnlib eval --run-dir runs/ddqn            # 10 scenarios
    python -m dqnlib plot --run-dir runs/ddqn --out curve.png
    python -m dqnlib campaign experiments/part1_matrix.toml --status          # a spec's runs
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path
from typing import Any

from .config import PRESETS, DQNConfig, preset

PYTHON_WORDS = {"True": True, "False": False, "None": None}
"""Python's spellings, taken as JSON's true/false/null: the string "False" would be truthy."""

VALUES_HELP = "values are JSON (3e-4, true, false, null, [256, 256]) or a bare word (loss=mse)"


def _value(text: str, what: str, key: str) -> Any:
    """A --set/--env-set value: JSON, True/False/None, or a bare word. Text that starts like a
    number, list, object or quoted string but is not valid JSON is an error, not a string."""
    if text in PYTHON_WORDS:
        return PYTHON_WORDS[text]
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        if not text or text[0] in '[{"+-.0123456789':
            raise ValueError(
                f"{what} {key}={text}: not valid JSON ({e.msg} at character {e.pos}); "
                + VALUES_HELP
            ) from None
        return text  # a bare string, e.g. loss=mse


def parse_sets(items: list[str] | None, what: str) -> dict[str, Any]:
    """``["lr=3e-4", "hidden=[256,256]"]`` -> ``{"lr": 0.0003, "hidden": [256, 256]}``."""
    out: dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise SystemExit(f"error: {what} {item!r} must look like key=value")
        k, v = item.split("=", 1)
        out[k.strip()] = _value(v.strip(), what, k.strip())
    return out


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"{n} is not allowed: must be an integer >= 1")
    return n


def load_run_config(run_dir: Path) -> dict[str, Any]:
    """A run's config.json, checked to hold the 'dqn' and 'env' blocks the CLI reads."""
    from .runs import load_json

    path = run_dir / "config.json"
    saved = load_json(path)
    if not isinstance(saved, dict):
        raise ValueError(f"{path}: not a run's config.json (a JSON object with 'dqn' and 'env')")
    for key in ("dqn", "env"):
        if not isinstance(saved.get(key), dict):
            raise ValueError(
                f"{path}: no {key!r} block (a JSON object): not a run's config.json, which "
                "holds 'dqn' (the DQNConfig) and 'env' (e.g. {\"name\": \"CartPole-v1\"})"
            )
    return saved


def _set_threads(n: int, stock_kernels: bool = False) -> None:
    """torch's CPU threads and, with ``stock_kernels``, torch's own kernels instead of those
    of dqnlib.kernels (the same maths either way)."""
    import torch

    from .kernels import set_fast_kernels

    torch.set_num_threads(n)
    set_fast_kernels(not stock_kernels)


def _sigterm_as_interrupt() -> None:
    """A kill (SIGTERM) or Ctrl-C saves a checkpoint, like Ctrl-C in a notebook does."""

    def handler(signum, _frame):
        raise KeyboardInterrupt(f"signal {signum}")

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)  # background jobs start with SIGINT ignored


def cmd_train(a: argparse.Namespace) -> int:
    from .envs import check_spaces, make_env
    from .train import train

    run_dir = Path(a.run_dir)
    if a.resume:
        if not (run_dir / "config.json").exists():
            raise FileNotFoundError(
                f"{run_dir / 'config.json'} does not exist: nothing to resume (the run was "
                "stopped before it wrote one, or this is not a run dir); start afresh with "
                "--overwrite (and --env, --method, --set as for a new run)"
            )
        saved = load_run_config(run_dir)
        try:
            config = DQNConfig.from_dict(saved["dqn"])
        except (TypeError, ValueError) as e:
            raise ValueError(f"{run_dir / 'config.json'}: {e}") from e
        env_config = saved["env"]
        if a.set or a.env_set or a.env:
            print("note: --resume uses the saved config; --set/--env-set/--env are ignored")
    else:
        config = preset(a.method, **parse_sets(a.set, "--set"))
        env_config = {"name": a.env or "carracing", **parse_sets(a.env_set, "--env-set")}
    _set_threads(a.threads, a.stock_kernels)
    _sigterm_as_interrupt()
    n_envs = a.n_envs or (saved.get("n_envs", 1) if a.resume else 1)
    envs = [make_env(env_config) for _ in range(n_envs)]
    check_spaces(envs[0], env_config)
    res = train(
        envs if n_envs > 1 else envs[0],
        config,
        a.steps,
        run_dir,
        resume=a.resume,
        overwrite=a.overwrite,
        env_config=env_config,
        stop_at=a.stop_at,
        max_episodes=a.max_episodes,
        checkpoint_every=a.checkpoint_every,
        save_replay=a.save_replay,
        progress=not a.no_progress,
        overlap=True if a.overlap else None,  # None: workers for several envs, not for one
        allow_inexact_resume=a.allow_inexact_resume,
    )
    rets = res.returns()
    last = rets[-20:].mean() if len(rets) else float("nan")
    print(
        json.dumps(
            {
                "run_dir": str(run_dir),
                "stop_reason": res.stop_reason,
                "steps": res.steps,
                "frames": res.frames,
                "episodes": len(rets),
                "mean_last_20": round(float(last), 2),
            }
        )
    )
    if a.eval:
        return cmd_eval(argparse.Namespace(**{**vars(a), "which": "best", "episodes": None}))
    return 0


def cmd_eval(a: argparse.Namespace) -> int:
    from .runs import RunLockedError, lock_run_dir, refuse_links, unlock_run_dir

    if a.out is not None and (Path(a.out).name != a.out or a.out in ("", ".", "..")):
        raise ValueError(f"--out {a.out!r} must be a file name inside the run dir, not a path")
    run_dir = Path(a.run_dir)
    saved = load_run_config(run_dir)
    try:  # while a trainer (or another evaluation) holds the run, its model.pt is changing
        lock = lock_run_dir(run_dir)
    except RunLockedError as e:
        raise RunLockedError(
            f"{run_dir} is in use by another process (pid {e.pid}: a training or an "
            "evaluation); evaluate it once that process has ended",
            e.pid,
        ) from None
    try:
        refuse_links(run_dir)
        return _evaluate(a, run_dir, saved["env"])
    finally:
        unlock_run_dir(lock)


def _evaluate(a: argparse.Namespace, run_dir: Path, env_config: dict[str, Any]) -> int:
    """``eval``'s work, with the run's lock held: the policy's episodes, then the eval file
    (recording the policy it evaluated: model.pt's step, the weights' sha256)."""
    from .envs import env_spaces, make_env
    from .evaluate import eval_seeds, evaluate
    from .naming import eval_file
    from .runs import EVAL_RECORD, load_policy, save_json

    _set_threads(a.threads)
    # the env name and settings checked by building it; its spaces check model.pt
    obs_shape, n_actions = env_spaces(env_config)
    policy = load_policy(run_dir, a.which, obs_shape=obs_shape, n_actions=n_actions)
    carracing = env_config.get("name") == "carracing"
    default = 5 if carracing else 10  # CarRacing: 5 tracks per kind, the brief's 10 scenarios
    n = default if a.episodes is None else a.episodes
    if carracing:
        from .carracing import evaluate_carracing

        cfg = {k: v for k, v in env_config.items() if k != "name"}
        res = evaluate_carracing(policy, cfg, n_per_kind=n, progress=not a.no_progress)
    else:
        res = evaluate(
            policy, lambda: make_env(env_config), eval_seeds(n), progress=not a.no_progress
        )
    res["policy"] = a.which
    if getattr(policy, "record", None) is not None:  # the weights it evaluated
        res[EVAL_RECORD] = policy.record
    # One rule for the CLI and the campaign: the file is named by the episodes in all.
    out = run_dir / (a.out or eval_file(2 * n if carracing else n))
    save_json(out, res)
    print(
        json.dumps({"eval": str(out), "mean": round(res["mean"], 2), "std": round(res["std"], 2)})
    )
    return 0


def cmd_plot(a: argparse.Namespace) -> int:
    from . import plots
    from .runs import read_episodes

    runs = {Path(d).name: d for d in a.run_dir}
    for d in a.run_dir:
        if not read_episodes(d):
            raise ValueError(f"{Path(d) / 'episodes.csv'}: no episodes logged yet: nothing to plot")
    ax = plots.learning_curves(runs, x=a.x, goal=a.goal)
    print(plots.save(ax, a.out))
    return 0


def cmd_campaign(a: argparse.Namespace) -> int:
    from .campaign import parse_spec, run_campaign, summary

    campaign = parse_spec(a.spec, results=a.results)
    only = [x for item in a.only for x in item.split(",")] if a.only else None
    if a.status:
        print(summary(campaign, only))
        return 0
    from .campaign import parse_start_until

    until = parse_start_until(a.start_until) if a.start_until else None  # before any setup
    if until is not None and a.engine == "ray":
        raise ValueError("--start-until works with the local engine (Ray schedules its trials)")
    _set_threads(a.threads, a.stock_kernels)
    _sigterm_as_interrupt()
    if a.engine == "ray":  # the same runs as Ray Tune trials (dqnlib/ray_engine.py)
        from .ray_engine import run_ray

        return run_ray(campaign, only=only, cpus_per_trial=a.cpus_per_trial,
                       gpus_per_trial=a.gpus_per_trial, threads=a.threads,
                       address=a.ray_address, log=lambda m: print(m, flush=True))  # fmt: skip
    return run_campaign(campaign, only=only, jobs=a.jobs, progress=a.progress,
                        save_replay=a.save_replay, stock_kernels=a.stock_kernels,
                        start_until=until, allow_inexact_resume=a.allow_inexact_resume,
                        log=lambda m: print(m, flush=True))  # fmt: skip


STOCK_KERNELS_HELP = (
    "torch's own CPU kernels instead of dqnlib.kernels' faster ones for the same maths (first "
    "conv layer's weight gradient, fused Adam); results differ by rounding"
)

INEXACT_HELP = (
    "resume a run whose checkpoint names a saved replay that is gone (deleted): the replay "
    "refills with the current policy, so the run goes on, but not exactly as if uninterrupted"
)


def build_parser() -> argparse.ArgumentParser:
    """The CLI: one subcommand per job, each built by its own function below."""
    p = argparse.ArgumentParser(
        prog="python -m dqnlib", description=" ".join(__doc__.split("\n\n")[0].split())
    )
    sub = p.add_subparsers(dest="cmd", required=True)
    for add in (_add_train, _add_eval, _add_plot, _add_campaign):
        add(sub)
    return p


def _add_train(sub) -> None:
    t = sub.add_parser("train", help="train an agent into a run directory")
    t.add_argument("--run-dir", required=True, help="where the run's files go")
    t.add_argument(
        "--env",
        default=None,  # None, not 'carracing', so --resume can tell whether --env was given
        help="'carracing', 'robotnav' or a Gymnasium id such as CartPole-v1 (default carracing)",
    )
    t.add_argument(
        "--method", default="double_dueling", choices=list(PRESETS), help="the DQN variant"
    )
    t.add_argument(
        "--steps", type=positive_int, required=True, help="budget in agent steps (total)"
    )
    t.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a DQNConfig field (JSON value)",
    )
    t.add_argument(
        "--env-set", action="append", metavar="KEY=VALUE", help="an env-factory keyword argument"
    )
    fresh = t.add_mutually_exclusive_group()
    fresh.add_argument("--resume", action="store_true", help="continue the run in --run-dir")
    fresh.add_argument(
        "--overwrite",
        action="store_true",
        help="start afresh in a --run-dir that holds files (removes the run's own files)",
    )
    t.add_argument("--stop-at", type=float, help="stop once the 20-episode mean exceeds this")
    t.add_argument("--max-episodes", type=positive_int, help="stop after this many episodes")
    t.add_argument(
        "--checkpoint-every", type=positive_int, default=10_000, help="agent steps (10000)"
    )
    t.add_argument("--save-replay", action="store_true", help="save replay with checkpoints")
    t.add_argument("--allow-inexact-resume", action="store_true", help=INEXACT_HELP)
    t.add_argument("--eval", action="store_true", help="evaluate the best policy afterwards")
    t.add_argument("--threads", type=positive_int, default=1, help="torch CPU threads (default 1)")
    t.add_argument(
        "--overlap",
        action="store_true",
        help="step the env in a worker process while the learner updates (same results; pays "
        "where env and learner get a physical core each, not on a 2-vCPU box)",
    )
    t.add_argument(
        "--n-envs",
        type=positive_int,
        default=None,
        help="envs stepped side by side, each in its own worker process, one batched forward "
        "pass acting for all, updates per env step as with one (default 1; --resume: the "
        "run's own). The results depend on it",
    )
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.add_argument("--stock-kernels", action="store_true", help=STOCK_KERNELS_HELP)
    t.set_defaults(func=cmd_train, out=None)


def _add_eval(sub) -> None:
    e = sub.add_parser("eval", help="evaluate a run's policy; writes eval.json into the run")
    e.add_argument("--run-dir", required=True, help="a run directory with model.pt")
    e.add_argument("--which", default="best", choices=["best", "final"], help="which policy")
    e.add_argument(
        "--episodes",
        type=positive_int,
        help="CarRacing: tracks per kind (default 5: the 10 scenarios); other envs: episodes "
        "(10); another count writes eval_N.json (N episodes in all), not eval.json",
    )
    e.add_argument("--out", help="file name inside the run dir (default eval.json / eval_N.json)")
    e.add_argument("--threads", type=positive_int, default=1, help="torch CPU threads (default 1)")
    e.add_argument("--no-progress", action="store_true", help="no progress bar")
    e.set_defaults(func=cmd_eval)


def _add_plot(sub) -> None:
    pl = sub.add_parser("plot", help="learning curves of one or more runs")
    pl.add_argument("--run-dir", required=True, nargs="+", help="run directories")
    pl.add_argument("--out", required=True, help="image file to write")
    pl.add_argument("--x", default="frames", choices=["frames", "steps", "episode"])
    pl.add_argument("--goal", type=float, default=200.0, help="goal line (default 200)")
    pl.set_defaults(func=cmd_plot)


def _add_campaign(sub) -> None:
    c = sub.add_parser(
        "campaign",
        help="train, validate and evaluate every run of a spec file (rerun to continue it)",
    )
    c.add_argument(
        "spec", help="the campaign's .toml or .json spec, e.g. experiments/part1_matrix.toml"
    )
    c.add_argument("--status", action="store_true", help="print the table of runs and exit")
    c.add_argument("--only", action="append", help="run only these runs (names, comma-separated)")
    c.add_argument("--jobs", type=positive_int, default=1,
                   help="runs at a time, each in its own process (default 1; with 1 torch "
                   "thread and no --overlap a training uses one core: on 2 real cores two "
                   "runs at once go nearly 2x in all, on 2 vCPUs that share a physical core "
                   "less; bench/recipe_throughput.py --pair measures it; a spec's n_envs "
                   "combines with it: each run then steps n_envs worker processes)")  # fmt: skip
    c.add_argument("--results", default="results", help="root of the results tree")
    c.add_argument("--threads", type=positive_int, default=1, help="torch threads per run")
    c.add_argument("--progress", action="store_true", help="tqdm bar per run")
    c.add_argument("--stock-kernels", action="store_true", help=STOCK_KERNELS_HELP)
    c.add_argument("--save-replay", action="store_true",
                   help="save the replay with each checkpoint, so a run killed or stopped "
                   "half-way resumes exactly (on disk, removed when the run finishes; "
                   "CarRacing: ~0.7 GiB at 100k grey frames, 4.2 GiB at 200k RGB)")  # fmt: skip
    c.add_argument("--allow-inexact-resume", action="store_true", help=INEXACT_HELP)
    c.add_argument("--start-until", metavar="HH:MM",
                   help="start or resume no training after this time (HH:MM: its next "
                   "occurrence, local time; or an ISO date and time): a run started "
                   "before it trains on to its budget")  # fmt: skip
    c.add_argument("--engine", choices=["local", "ray"], default="local",
                   help="local: this process (default); ray: each run a Ray Tune trial "
                   "(pip install -e '.[sweep]')")  # fmt: skip
    c.add_argument("--cpus-per-trial", type=float, default=2.0,
                   help="ray: CPUs a trial reserves (default 2: learner, env worker)")  # fmt: skip
    c.add_argument("--gpus-per-trial", type=float, default=0.0, help="ray: GPUs per trial")
    c.add_argument("--ray-address", default=None,
                   help="ray: a running cluster ('auto'); default: start a local Ray")  # fmt: skip
    c.set_defaults(func=cmd_campaign)


def main(argv: list[str] | None = None) -> int:
    from .worker import EnvWorkerError

    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, TypeError, OSError, EnvWorkerError) as e:  # OSError: a full disk, ...
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
