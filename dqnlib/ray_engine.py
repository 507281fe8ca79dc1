"""The campaign runner's second engine: the same runs as Ray Tune trials, for more machines.

``python -m dqnlib campaign SPEC --engine ray`` runs every run of the spec that is not done yet
as one trial of a :class:`ray.tune.Tuner` (``tune.grid_search`` over the run names), each
trial asking for what one training needs (``cpus_per_trial``, default 2: the learner and the
env worker). A trial calls the local engine's own :func:`dqnlib.campaign.run_one`, so it trains,
validates, checkpoints and evaluates exactly as ``--engine local`` does and writes the same run
dir under ``results/`` (paths are made absolute first: Ray runs a trial in a working dir of its
own). The notebooks and report read those dirs unchanged. Ray only places trials; there is no
scheduler of ours.

Resuming: a run dir is its own checkpoint (``checkpoint.pt``, see :mod:`dqnlib.runs`), so a trial
that was cut off resumes its run where it stopped. The Tuner's state lives in (git-ignored)
``<campaign>/.ray/<campaign>-<hash of the runs left>``: rerunning with the same runs left
restores it (``Tuner.can_restore`` / ``Tuner.restore(..., resume_errored=True)``); once some runs
have finished, the runs left make a new, smaller experiment; with none left, Ray is not started.

On a cluster (``--ray-address auto``) every node needs this package installed and ``results/``
on a filesystem all nodes share.

Needs the ``sweep`` extra: ``pip install -e ".[sweep]"`` (``ray[tune]``).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

from .campaign import (
    SKIP_STATES,
    Campaign,
    parse_spec,
    prepare,
    run_one,
    run_state,
    select_runs,
    summary,
)


def experiment_name(campaign: Campaign, names: list[str]) -> str:
    """``<campaign>-<8 hex digits>``: the same runs left give the same (restorable) experiment.

    >>> from dqnlib.campaign import Campaign
    >>> c = Campaign("st", Path("results/x/st"), [])
    >>> experiment_name(c, ["b", "a"]) == experiment_name(c, ["a", "b"])
    True
    >>> experiment_name(c, ["a"]) == experiment_name(c, ["a", "b"])
    False
    """
    digest = hashlib.sha256("\n".join(sorted(names)).encode()).hexdigest()[:8]
    return f"{campaign.name}-{digest}"


def _trial(config: dict[str, Any]) -> None:
    """One Ray trial: one run of the campaign, by the local engine's code."""
    import torch
    from ray import tune

    torch.set_num_threads(config["threads"])
    # Ray has changed the working dir: spec and results are absolute paths.
    campaign = parse_spec(config["spec"], results=config["results"])
    run = next((r for r in campaign.runs if r.name == config["run"]), None)
    if run is None:
        raise ValueError(f"run {config['run']!r} is no longer in {config['spec']}")
    outcome = run_one(campaign, run, log=lambda m: print(m, flush=True))
    state, detail = run_state(campaign, run)
    tune.report({"outcome": outcome, "state": state, "detail": detail})
    if state != "done":  # errored: the next `--engine ray` restores it with resume_errored
        raise RuntimeError(f"{run.name} is not done after its trial: {state} ({detail})")


def run_ray(
    campaign: Campaign,
    *,
    only: list[str] | None = None,
    cpus_per_trial: float = 2,
    gpus_per_trial: float = 0,
    threads: int = 1,
    address: str | None = None,
    storage: str | Path | None = None,
    log=print,
) -> int:
    """Bring every run of the campaign to 'done' as Ray Tune trials; returns 0 when all the
    campaign's own runs are done, 1 otherwise (rerun the same command to continue).

    Args:
        campaign: a parsed spec (:func:`dqnlib.campaign.parse_spec`).
        only: run only these runs (names).
        cpus_per_trial, gpus_per_trial: the resources Ray reserves for one trial.
        threads: torch threads in a trial.
        address: a running Ray cluster (``"auto"``, ``"ray://host:10001"``); None starts a
            local Ray instance unless one is initialised already (``ray.init(...)`` first to
            choose its size).
        storage: where the Tuner keeps its state (default ``<campaign root>/.ray``).
    """
    try:
        import ray
        from ray import tune
    except ImportError:
        raise ValueError(
            "--engine ray needs Ray Tune: pip install -e '.[sweep]' (ray[tune])"
        ) from None
    runs = select_runs(campaign, only)
    prepare(campaign)
    log(summary(campaign))
    todo = [r.name for r in runs if run_state(campaign, r)[0] not in SKIP_STATES]
    if not todo:
        log("ray: no run left to train or evaluate")
        return 0
    spec = campaign.spec_path
    if spec is None:
        raise ValueError("the ray engine needs a campaign parsed from a spec file")
    # The trial re-reads the spec: give it the results root this campaign was parsed with.
    results = campaign.root.resolve().parents[1]
    storage = Path(storage).resolve() if storage else campaign.root.resolve() / ".ray"
    name = experiment_name(campaign, todo)
    trainable = tune.with_resources(_trial, {"cpu": cpus_per_trial, "gpu": gpus_per_trial})
    if not ray.is_initialized():
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no reports to Ray's servers
        ray.init(address=address, include_dashboard=False)
    path = storage / name
    if tune.Tuner.can_restore(str(path)):
        log(f"ray: restoring {path} ({len(todo)} runs left)")
        tuner = tune.Tuner.restore(str(path), trainable, resume_errored=True)
    else:
        log(f"ray: {len(todo)} trials, {cpus_per_trial} CPUs / {gpus_per_trial} GPUs each")
        tuner = tune.Tuner(
            trainable,
            param_space={
                "run": tune.grid_search(todo),
                "spec": str(spec.resolve()),
                "results": str(results),
                "threads": threads,
            },
            tune_config=tune.TuneConfig(
                trial_name_creator=lambda t: t.config["run"],
                trial_dirname_creator=lambda t: t.config["run"],
            ),
            run_config=tune.RunConfig(name=name, storage_path=str(storage), verbose=1),
        )
    grid = tuner.fit()
    for err in grid.errors:
        log(f"ray: a trial failed: {err}")
    log(summary(campaign))
    left = [r.name for r in runs if run_state(campaign, r)[0] not in SKIP_STATES]
    if left:
        log(f"ray: {len(left)} runs not done ({', '.join(left)}); rerun to continue")
    return int(bool(left))
