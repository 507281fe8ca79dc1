"""Command line: ``python -m dqnlib train | eval | plot`` drive the same functions as the notebooks.

Examples::

    python -m dqnlib train --env carracing --method double_dueling --steps 60000 \\
        --run-dir results/carracing/ddqn_discrete --env-set early_stop_patience=25 --stop-at 600
    python -m dqnlib train --run-dir results/carracing/ddqn_discrete --resume --steps 80000
    python -m dqnlib eval --run-dir results/carracing/ddqn_discrete            # 10 scenarios
    python -m dqnlib plot --run-dir results/carracing/ddqn_discrete --out curve.png
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path
from typing import Any

from .config import PRESETS, DQNConfig, preset


def _value(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text  # a bare string, e.g. loss=mse


def parse_sets(items: list[str] | None, what: str) -> dict[str, Any]:
    """``["lr=3e-4", "hidden=[256,256]"]`` -> ``{"lr": 0.0003, "hidden": [256, 256]}``."""
    out: dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise SystemExit(f"error: {what} {item!r} must look like key=value")
        k, v = item.split("=", 1)
        out[k.strip()] = _value(v.strip())
    return out


def _set_threads(n: int) -> None:
    import torch

    torch.set_num_threads(n)


def _sigterm_as_interrupt() -> None:
    """A kill (SIGTERM) or Ctrl-C saves a checkpoint, like Ctrl-C in a notebook does."""

    def handler(signum, _frame):
        raise KeyboardInterrupt(f"signal {signum}")

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)  # background jobs start with SIGINT ignored


def cmd_train(a: argparse.Namespace) -> int:
    from .envs import make_env
    from .runs import load_json
    from .train import train

    run_dir = Path(a.run_dir)
    if a.resume:
        saved = load_json(run_dir / "config.json")
        config = DQNConfig.from_dict(saved["dqn"])
        env_config = saved["env"]
        if a.set or a.env_set or a.env:
            print("note: --resume uses the saved config; --set/--env-set/--env are ignored")
    else:
        config = preset(a.method, **parse_sets(a.set, "--set"))
        env_config = {"name": a.env or "carracing", **parse_sets(a.env_set, "--env-set")}
    _set_threads(a.threads)
    _sigterm_as_interrupt()
    env = make_env(env_config)
    res = train(
        env,
        config,
        a.steps,
        run_dir,
        resume=a.resume,
        env_config=env_config,
        stop_at=a.stop_at,
        max_episodes=a.max_episodes,
        checkpoint_every=a.checkpoint_every,
        save_replay=a.save_replay,
        progress=not a.no_progress,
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
    from .envs import make_env
    from .evaluate import eval_seeds, evaluate
    from .runs import load_json, load_policy, save_json

    run_dir = Path(a.run_dir)
    saved = load_json(run_dir / "config.json")
    env_config = saved["env"]
    _set_threads(a.threads)
    policy = load_policy(run_dir, a.which)
    if env_config.get("name") == "carracing":
        from .carracing import evaluate_carracing

        n = a.episodes or 5
        cfg = {k: v for k, v in env_config.items() if k != "name"}
        res = evaluate_carracing(policy, cfg, n_per_kind=n, progress=not a.no_progress)
    else:
        n = a.episodes or 10
        res = evaluate(
            policy, lambda: make_env(env_config), eval_seeds(n), progress=not a.no_progress
        )
    res["policy"] = a.which
    out = run_dir / (a.out or ("eval.json" if (a.episodes or 5) == 5 else f"eval_{n}.json"))
    save_json(out, res)
    print(
        json.dumps({"eval": str(out), "mean": round(res["mean"], 2), "std": round(res["std"], 2)})
    )
    return 0


def cmd_plot(a: argparse.Namespace) -> int:
    from . import plots

    runs = {Path(d).name: d for d in a.run_dir}
    ax = plots.learning_curves(runs, x=a.x, goal=a.goal)
    print(plots.save(ax, a.out))
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m dqnlib", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)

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
    t.add_argument("--steps", type=int, required=True, help="budget in agent steps (total)")
    t.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a DQNConfig field (JSON value)",
    )
    t.add_argument(
        "--env-set", action="append", metavar="KEY=VALUE", help="an env-factory keyword argument"
    )
    t.add_argument("--resume", action="store_true", help="continue the run in --run-dir")
    t.add_argument("--stop-at", type=float, help="stop once the 20-episode mean exceeds this")
    t.add_argument("--max-episodes", type=int, help="stop after this many episodes")
    t.add_argument("--checkpoint-every", type=int, default=10_000, help="agent steps (10000)")
    t.add_argument("--save-replay", action="store_true", help="save replay with checkpoints")
    t.add_argument("--eval", action="store_true", help="evaluate the best policy afterwards")
    t.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.set_defaults(func=cmd_train, out=None)

    e = sub.add_parser("eval", help="evaluate a run's policy; writes eval.json into the run")
    e.add_argument("--run-dir", required=True, help="a run directory with model.pt")
    e.add_argument("--which", default="best", choices=["best", "final"], help="which policy")
    e.add_argument(
        "--episodes",
        type=int,
        help="CarRacing: tracks per kind (default 5: the 10 scenarios); other envs: episodes (10)",
    )
    e.add_argument("--out", help="file name inside the run dir (default eval.json / eval_N.json)")
    e.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    e.add_argument("--no-progress", action="store_true", help="no progress bar")
    e.set_defaults(func=cmd_eval)

    pl = sub.add_parser("plot", help="learning curves of one or more runs")
    pl.add_argument("--run-dir", required=True, nargs="+", help="run directories")
    pl.add_argument("--out", required=True, help="image file to write")
    pl.add_argument("--x", default="frames", choices=["frames", "steps", "episode"])
    pl.add_argument("--goal", type=float, default=200.0, help="goal line (default 200)")
    pl.set_defaults(func=cmd_plot)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, FileNotFoundError, FileExistsError, TypeError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
