"""A campaign: many training runs described by one spec file, run idempotently.

``python -m dqnlib campaign experiments/part1_matrix.toml`` trains every run of the spec into
``results/<part>/<campaign>/<run>/``, validates during training, evaluates at the end, and can be
re-run at any time: finished runs are skipped, a run cut off half-way resumes from its
checkpoint (in a fresh clone without it, from its committed files; see dqnlib.runs), a trained
run without its evaluation gets evaluated. A summary table prints what is
done, running (another process holds its lock) and left.

A spec (TOML or JSON) holds the shared settings and the grid::

    name = "part1"                  # results/carracing/part1/
    env = "carracing"
    steps = 125_000                 # budget per run, in agent steps
    methods = ["dqn", "double", "dueling", "double_dueling"]
    seeds = [0, 1, 2]
    # n_envs = 2                    # optional: envs each training steps side by side (default 1)
    # main_modes = ["discrete"]     # optional: the main runs' modes (default: all of them)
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

A study varies one factor at a time around a baseline, the spec's main runs::

    baseline = "part1"              # optional: the main runs are results/<part>/part1/<run>,
                                    # trained by that campaign, reused here and never retrained
    [[vary]]                        # one factor: its values, each a run per method/mode/seed
    factor = "gamma"                # -> gamma=0.95-double_dueling-continuous-s0, ...
    dqn = { gamma = [0.95, 0.999] }
    [[vary]]
    factor = "network"
    labels = ["nature", "deep_head"]   # needed when a value is not a number, word or bool
    [vary.dqn]                      # several keys vary together: lists of the same length
    conv = [[[32, 8, 4], [64, 4, 2], [64, 3, 1]], [[16, 8, 4], [32, 4, 2]]]
    hidden = [[512], [512, 256]]
    [[vary]]
    factor = "frame_stack"
    env_settings = { frame_stack = [1, 2] }
    # steps = [..] may vary too (per value), e.g. to hold env frames fixed
    # seeds = [0, 1]                # optional: this factor's seeds (default: the main runs');
    #                               # seeds beyond the main runs' take their settings

A run that cannot go on (its checkpoint is lost, say) is closed before its budget: named in
``[closed]`` with the reason, it is evaluated as it stopped and then counts as done; its
config.json keeps ``completed: false`` and ``steps_done``, so every table labels it stopped::

    [closed]
    "double-continuous-s0" = "its checkpoint was lost; evaluated as it stopped"

A baseline in another campaign must have the same settings (DQNConfig, env, steps,
validation and test), checked against that campaign's frozen spec when it exists and against
each run's config.json; a mismatch is an error, never a silent comparison of unlike runs. A
vary value equal to the baseline's own setting is an error too (the baseline has those runs).

The package: :mod:`~dqnlib.campaign.model` (a parsed spec's types), :mod:`~dqnlib.campaign.spec`
(:func:`parse_spec`), :mod:`~dqnlib.campaign.study` (``[[vary]]`` and the comparison with a
baseline), :mod:`~dqnlib.campaign.state` (what is done, running and left; the summary) and
:mod:`~dqnlib.campaign.runner` (training and evaluation: :func:`run_one`, which every engine
calls). Run names are made by :mod:`dqnlib.naming`.
"""

from __future__ import annotations

from .model import Campaign, Factor, RunSpec, eval_file
from .runner import (
    check_envs,
    evaluate_run,
    parse_start_until,
    prepare,
    remove_replays,
    run_campaign,
    run_one,
    too_late,
    train_run,
)
from .spec import EXTRA_KEYS, SPEC_KEYS, parse_spec
from .state import (
    SKIP_STATES,
    compute_totals,
    frames_left,
    last_logged,
    run_state,
    select_runs,
    summary,
)
from .study import LABEL_CHARS, VARY_KEYS
from .study import _meta_differences as _meta_differences  # dqnlib.analysis compares run dirs

__all__ = [
    "EXTRA_KEYS",
    "LABEL_CHARS",
    "SKIP_STATES",
    "SPEC_KEYS",
    "VARY_KEYS",
    "Campaign",
    "Factor",
    "RunSpec",
    "check_envs",
    "compute_totals",
    "eval_file",
    "evaluate_run",
    "frames_left",
    "last_logged",
    "parse_spec",
    "parse_start_until",
    "prepare",
    "remove_replays",
    "run_campaign",
    "run_one",
    "run_state",
    "select_runs",
    "summary",
    "too_late",
    "train_run",
]
