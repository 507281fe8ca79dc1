"""Running a campaign: train, validate and evaluate each run that is not done yet.

:func:`run_one` brings one run as far as it goes now; the local engine (:func:`run_campaign`,
in this process or one subprocess per run under ``jobs``) and the Ray engine
(:mod:`dqnlib.ray_engine`, one trial per run) both call it, so every engine trains and
evaluates a run the same way and writes the same run dir.
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import threading
from concurrent.futures import ThreadPoolExecutor
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

from ..carracing import eval_env_config, evaluate_carracing, make_carracing
from ..config import preset
from ..envs import env_spaces, make_env
from ..evaluate import Validation, eval_seeds, evaluate, validation_seeds
from ..robotnav_eval import evaluate_run as evaluate_robot
from ..robotnav_eval import held_out_env_config
from ..runs import (
    EVAL_RECORD,
    REPLAY_CHUNKS,
    RunLockedError,
    atomic_write_text,
    lend_lock,
    load_json,
    load_policy,
    lock_run_dir,
    policy_record,
    refuse_link,
    refuse_links,
    save_json,
    stale_evaluation,
    unlock_run_dir,
)
from ..train import train
from .model import Campaign, RunSpec, eval_file
from .state import SKIP_STATES, run_state, select_runs, summary


def _validation(campaign: Campaign, run: RunSpec, gamma: float) -> Validation | None:
    """The run's validation: greedy episodes on fixed tracks (CarRacing), random start/goal
    pairs from the validation seeds (RobotNav) or seeds of any other env; None without one."""
    v = campaign.validation
    if not v:
        return None
    every, tracks, select = v.get("every", 10_000), v.get("tracks", 5), v.get("select", "return")
    if run.env["name"] == "carracing":
        env_cfg = {k: x for k, x in run.env.items() if k != "name"}
        cfg = eval_env_config(env_cfg, randomize=bool(env_cfg.get("randomize", False)))
        return Validation(lambda: make_carracing(**cfg), validation_seeds(tracks), every, gamma,
                          select=select)  # fmt: skip
    if run.env["name"] == "robotnav":
        held_out = held_out_env_config(run.env)
        return Validation(lambda: make_env(held_out), validation_seeds(v.get("pairs", 100)),
                          every, gamma, select=select)  # fmt: skip
    return Validation(lambda: make_env(run.env), validation_seeds(tracks), every, gamma,
                      select=select)  # fmt: skip


def check_envs(campaign: Campaign, runs: list[RunSpec]) -> None:
    """Build each distinct env of ``runs`` once (then close it), so a wrong env setting (a
    RobotNav key, a CarRacing value such as frame_stack = 0 or an unknown action_set) fails
    now, naming the spec and the run, not when its run starts after the others have trained."""
    seen: set[str] = set()
    for run in runs:
        key = json.dumps(run.env, sort_keys=True, default=repr)
        if key in seen:
            continue
        seen.add(key)
        try:
            env_spaces(run.env)
        except (TypeError, ValueError, RuntimeError) as e:
            raise ValueError(f"{campaign.spec_path}, run {run.name}: env settings: {e}") from None


def evaluate_run(campaign: Campaign, run: RunSpec, log=print) -> None:
    """The test evaluations of a trained run (its 'best' policy, chosen by validation) that
    are missing or stale (of another policy than model.pt holds now); each file records the
    policy it evaluated (``evaluated``: model.pt's step and the weights' sha256). Call it with
    the run's lock held."""
    d = campaign.run_dir(run)
    meta = load_json(d / "config.json")
    chosen = "validation" if campaign.validation else "rolling training mean"
    done = {"completed": bool(meta.get("completed")), "steps_done": meta.get("steps_done"),
            "total_steps": meta.get("total_steps")}  # fmt: skip

    def needed(name: str) -> bool:
        return not (d / name).exists() or stale_evaluation(d, name) is not None

    if campaign.test_pairs is not None:  # robotnav: success/collision/timeout, hard cases
        if needed("eval.json"):
            log(f"{run.name}: test evaluation on {campaign.test_pairs} start/goal pairs")
            record = policy_record(d / "model.pt", ("best", "final"))  # what evaluate_robot runs
            res = evaluate_robot(d, n=campaign.test_pairs, save=False, device=None)
            save_json(d / "eval.json", res | {"chosen_by": chosen} | done | {EVAL_RECORD: record})
        return
    obs_shape, n_actions = env_spaces(run.env)  # a model.pt for another env: a clear error
    policy = load_policy(d, "best", obs_shape=obs_shape, n_actions=n_actions)
    record = {EVAL_RECORD: policy.record}  # the weights evaluated: model.pt's step, sha256
    offset = 0
    for n in campaign.test_per_kind:
        out = d / eval_file(n)
        if needed(out.name):
            log(f"{run.name}: test evaluation on {n} + {n} tracks -> {out.name}")
            res = _test_episodes(policy, run.env, n, offset)
            res |= {"policy": "best", "chosen_by": chosen} | done | record
            save_json(out, res)
        # The 10-scenario seeds (offset 0) and the larger set's seeds never overlap.
        offset += 2 * n


def _test_episodes(policy: Any, env: dict[str, Any], n: int, offset: int) -> dict[str, Any]:
    """``n`` + ``n`` test episodes from seed ``offset`` on: CarRacing's tracks of each colour
    kind, or ``2 n`` seeds of any other env."""
    if env["name"] == "carracing":
        cfg = {k: v for k, v in env.items() if k != "name"}
        return evaluate_carracing(policy, cfg, n_per_kind=n, seed_offset=offset)
    return evaluate(policy, lambda: make_env(env), eval_seeds(2 * n, offset))


def train_run(campaign: Campaign, run: RunSpec, progress: bool = False, log=print,
              save_replay: bool = False, allow_inexact_resume: bool = False) -> str:  # fmt: skip
    """Train (or resume) one run to its budget; returns the stop reason. ``save_replay``: the
    replay goes with each checkpoint (see ``train``), so a kill or Ctrl-C resumes exactly.
    ``allow_inexact_resume``: a lost replay file refills (see ``train``).

    Raises:
        RunLockedError: another process holds the run dir; nothing in it was touched.
    """
    if not campaign.trains(run):
        raise ValueError(f"{run.name} is campaign {campaign.baseline}'s run; it trains it")
    d = campaign.run_dir(run)
    cfg = preset(run.method, **run.dqn)
    with lend_lock(d):  # the stale evaluations go and the training runs under one lock
        resume = (d / "config.json").exists()
        for name in campaign.eval_files():  # evaluations of an earlier, shorter budget
            refuse_link(d / name).unlink(missing_ok=True)
        # n_envs > 1: envs stepped side by side (train's list of envs), each in its worker
        envs = [make_env(run.env) for _ in range(campaign.n_envs)]
        try:
            res = train(
                envs if len(envs) > 1 else envs[0],
                cfg,
                run.steps,
                d,
                resume=resume,
                env_config=run.env,
                checkpoint_every=campaign.checkpoint_every,
                save_replay=save_replay,
                progress=progress,
                validation=_validation(campaign, run, cfg.gamma),
                log=lambda m: log(f"{run.name}: {m}"),
                allow_inexact_resume=allow_inexact_resume,
            )
        finally:
            for env in envs:
                env.close()
    return res.stop_reason


def prepare(campaign: Campaign) -> None:
    """Create the campaign's dir and put a frozen copy of the spec beside the runs."""
    campaign.root.mkdir(parents=True, exist_ok=True)
    if campaign.spec_path is not None:  # replaced, never written through a link
        frozen = campaign.root / f"spec{campaign.spec_path.suffix}"
        atomic_write_text(frozen, campaign.spec_path.read_text())


def remove_replays(run_dir: Path) -> list[str]:
    """Delete a finished run's replay files (GBs for CarRacing; only a resume needs them). A
    replay_chunks/ that is a link is refused (LinkedFileError) before anything is removed; a
    link among the files is removed itself, never what it points to."""
    chunks = refuse_link(run_dir / REPLAY_CHUNKS)
    gone = []
    for p in sorted(run_dir.glob("replay*.pt")):
        p.unlink()
        gone.append(p.name)
    if chunks.is_dir():
        shutil.rmtree(chunks)
        gone.append(REPLAY_CHUNKS)
    return gone


def run_one(campaign: Campaign, run: RunSpec, progress: bool = False, log=print,
            save_replay: bool = False, allow_inexact_resume: bool = False) -> str:  # fmt: skip
    """Bring one run as far as it goes now: 'skipped' (done, or not this process's),
    'done', 'interrupted', or 'stopped' (before its budget; it resumes next time)."""
    state, detail = run_state(campaign, run)
    if state in SKIP_STATES:
        return "skipped"
    if state in ("new", "resume"):
        log(f"{run.name}: {'start' if state == 'new' else 'resume: ' + detail}")
        try:
            reason = train_run(campaign, run, progress=progress, log=log, save_replay=save_replay,
                               allow_inexact_resume=allow_inexact_resume)  # fmt: skip
        except RunLockedError:  # another campaign process took it a moment ago: its run now
            log(f"{run.name}: another process started it first; skipped")
            return "skipped"
        if reason == "interrupted":
            log(f"{run.name}: interrupted; rerun the same command to continue")
            return "interrupted"
        if run_state(campaign, run)[0] not in ("evaluate", "done"):
            log(f"{run.name}: stopped before its budget ({reason}); it will resume")
            return "stopped"
        gone = remove_replays(campaign.run_dir(run))
        if gone:
            log(f"{run.name}: trained; removed {', '.join(gone)}")
    try:  # the test evaluation holds the run's lock too: a second worker skips it
        lock = lock_run_dir(campaign.run_dir(run))
    except RunLockedError:
        log(f"{run.name}: another process is evaluating it; skipped")
        return "skipped"
    try:
        refuse_links(campaign.run_dir(run))  # the evaluation reads model.pt, writes eval files
        evaluate_run(campaign, run, log=log)
    finally:
        unlock_run_dir(lock)
    log(f"{run.name}: done")
    return "done"


def run_campaign(
    campaign: Campaign,
    *,
    only: list[str] | None = None,
    jobs: int = 1,
    progress: bool = False,
    save_replay: bool = False,
    stock_kernels: bool = False,
    start_until: datetime | None = None,
    allow_inexact_resume: bool = False,
    log=print,
) -> int:
    """Bring every run of the campaign to 'done'; returns 0, or 1 if a run was interrupted.
    ``save_replay``: checkpoints carry the replay (exact resume after a kill; see ``train``).
    ``allow_inexact_resume``: a run whose saved replay was lost refills it (see ``train``).
    ``start_until``: start (or resume) no training after this time; a run that started before
    it trains on to its budget, and trained runs still get their evaluation."""
    runs = select_runs(campaign, only)
    check_envs(campaign, [r for r in runs if run_state(campaign, r)[0] not in SKIP_STATES])
    prepare(campaign)
    log(summary(campaign))
    if jobs > 1:
        return _run_parallel(campaign, runs, jobs, log, save_replay, stock_kernels, start_until,
                             allow_inexact_resume)  # fmt: skip
    for run in runs:
        if too_late(campaign, run, start_until):
            log(f"{run.name}: not started, it is past --start-until {start_until:%Y-%m-%d %H:%M}")
            continue
        got = run_one(campaign, run, progress, log, save_replay, allow_inexact_resume)
        if got == "interrupted":
            return 1
    log(summary(campaign))
    return 0


def too_late(campaign: Campaign, run: RunSpec, start_until: datetime | None) -> bool:
    """Whether ``run`` would start or resume a training after ``start_until``."""
    if start_until is None or datetime.now() <= start_until:
        return False
    return run_state(campaign, run)[0] in ("new", "resume")


def parse_start_until(text: str, now: datetime | None = None) -> datetime:
    """``HH:MM`` (its next occurrence, local time) or an ISO date and time.

    >>> now = datetime(2026, 12, 18, 23, 50)
    >>> parse_start_until("01:25", now), parse_start_until("23:55", now)
    (datetime.datetime(2026, 12, 19, 1, 25), datetime.datetime(2026, 12, 18, 23, 55))
    >>> parse_start_until("2026-12-19T02:00")
    datetime.datetime(2026, 12, 19, 2, 0)
    """
    now = now or datetime.now()
    try:
        if len(text) <= 5 and ":" in text:
            t = datetime.strptime(text, "%H:%M")
            at = now.replace(hour=t.hour, minute=t.minute, second=0, microsecond=0)
            return at if at > now else at + timedelta(days=1)
        return datetime.fromisoformat(text)
    except ValueError:
        raise ValueError(
            f"--start-until {text!r}: want HH:MM (its next occurrence) or an ISO date and time "
            "such as 2026-12-19T02:00"
        ) from None


def _run_parallel(campaign: Campaign, runs: list[RunSpec], jobs: int, log,
                  save_replay: bool = False, stock_kernels: bool = False,
                  start_until: datetime | None = None,
                  allow_inexact_resume: bool = False) -> int:  # fmt: skip
    """One subprocess per run (``--only NAME``), at most ``jobs`` at a time.

    A Ctrl-C or a kill (SIGTERM, which the CLI turns into KeyboardInterrupt) stops it as it
    stops a sequential campaign: no further run starts, each running child gets one SIGINT (it
    saves its checkpoint, with its replay under ``save_replay``) and is waited for, and the
    return is 1. Each child runs in a session of its own, so a terminal's Ctrl-C reaches it only
    through this one signal: a second one mid-save would cost the checkpoint. A child that ends
    interrupted or failed (nonzero exit) stops new starts too; the others train on to the end.
    """
    spec = str(campaign.spec_path)
    todo = [r for r in runs if run_state(campaign, r)[0] not in SKIP_STATES]
    stop = threading.Event()
    lock = threading.Lock()
    running: dict[str, subprocess.Popen] = {}

    def one(run: RunSpec) -> int:
        if stop.is_set():
            return 0
        if too_late(campaign, run, start_until):
            log(f"{run.name}: not started, it is past --start-until {start_until:%Y-%m-%d %H:%M}")
            return 0
        cmd = [sys.executable, "-m", "dqnlib", "campaign", spec, "--only", run.name,
               "--results", str(campaign.root.parents[1])]  # fmt: skip
        cmd += ["--save-replay"] if save_replay else []
        cmd += ["--stock-kernels"] if stock_kernels else []
        cmd += ["--allow-inexact-resume"] if allow_inexact_resume else []
        with lock:  # no start once stop is set: the interrupt handler sees every child
            if stop.is_set():
                return 0
            running[run.name] = proc = subprocess.Popen(cmd, start_new_session=True)
        try:
            code = proc.wait()
        finally:
            with lock:
                running.pop(run.name, None)
        if code != 0 and not stop.is_set():
            stop.set()
            log(f"{run.name}: exited with code {code}; no further run starts")
        return code

    pool = ThreadPoolExecutor(max_workers=jobs)
    futures = [pool.submit(one, r) for r in todo]
    try:
        codes = [f.result() for f in futures]
    except KeyboardInterrupt:
        stop.set()
        with lock:
            children = list(running.items())
        log("interrupted: no further run starts; "
            + (f"{', '.join(n for n, _ in children)} save their checkpoints"
               if children else "no run was training"))  # fmt: skip
        for _, proc in children:
            proc.send_signal(signal.SIGINT)
        for name, proc in children:
            while True:
                try:
                    proc.wait()
                    break
                except KeyboardInterrupt:  # again: the children are saving; wait on
                    log(f"waiting for {name} to save its checkpoint (kill -9 abandons it)")
        pool.shutdown(wait=True, cancel_futures=True)
        log(summary(campaign))
        return 1
    pool.shutdown()
    log(summary(campaign))
    return int(any(codes))
