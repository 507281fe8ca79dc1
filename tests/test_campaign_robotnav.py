"""The campaign runner on the robot env: validation on start/goal pairs, eval.json of rates."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from dqnlib.campaign import parse_spec, run_campaign, run_state
from dqnlib.envs import make_env
from dqnlib.evaluate import eval_seeds, validation_seeds
from dqnlib.runs import load_json, load_policy

SPEC = """
name = "tiny"
env = "robotnav"
part = "robotnav"
steps = 300
checkpoint_every = 100
[dqn]
learning_starts = 64
batch_size = 16
hidden = [16]
[env_settings]
random_start_goal = false
[modes.pose]
mode = "PoseOnly"
[modes.map]
mode = "PoseAndLocalMapInline"
[validation]
every = 150
pairs = 3
[test]
pairs = 4
[[extra]]
name = "empty"
methods = ["double_dueling"]
modes = ["pose"]
seeds = [0]
env_settings = { scenario = "empty" }
[[extra]]
name = "obstacles"
methods = ["dqn"]
modes = ["map"]
seeds = [1]
steps = 200
env_settings = { scenario = "obstacles", actions = "creep" }
"""


def write(tmp_path, text=SPEC):
    p = tmp_path / "spec.toml"
    p.write_text(text)
    return p


def test_a_spec_of_extras_only_has_no_main_runs(tmp_path):
    c = parse_spec(write(tmp_path), results=tmp_path / "results")
    assert [r.name for r in c.runs] == ["empty-double_dueling-pose-s0", "obstacles-dqn-map-s1"]
    assert c.root == tmp_path / "results" / "robotnav" / "tiny"
    assert c.eval_files() == ["eval.json"] and c.test_pairs == 4
    assert c.runs[1].steps == 200 and c.runs[1].env["actions"] == "creep"


def test_spec_errors_for_robot_tests_and_validation(tmp_path):
    with pytest.raises(ValueError, match=r"\[test\]: \['per_kind'\] not allowed.*\['pairs'\]"):
        parse_spec(write(tmp_path, SPEC.replace("pairs = 4", "per_kind = [4]")))
    with pytest.raises(ValueError, match="pairs=0 must be an integer >= 1"):
        parse_spec(write(tmp_path, SPEC.replace("pairs = 4", "pairs = 0")))
    with pytest.raises(ValueError, match=r"\[validation\]: \['tracks'\] not allowed"):
        parse_spec(write(tmp_path, SPEC.replace("pairs = 3", "tracks = 3")))
    car = SPEC.replace('env = "robotnav"', 'env = "CartPole-v1"').replace("pairs = 3", "tracks = 3")
    with pytest.raises(ValueError, match=r"\[test\]: \['pairs'\] not allowed.*\['per_kind'\]"):
        parse_spec(write(tmp_path, car))


def test_robot_campaign_validates_on_pairs_and_tests_on_held_out_pairs(tmp_path):
    c = parse_spec(write(tmp_path), results=tmp_path / "results")
    assert run_campaign(c, log=lambda m: None) == 0
    assert [run_state(c, r)[0] for r in c.runs] == ["done", "done"]
    for run in c.runs:
        d = c.run_dir(run)
        ev = load_json(d / "eval.json")
        assert ev["n"] == 4 and ev["seeds"] == eval_seeds(4)
        assert ev["chosen_by"] == "validation" and ev["completed"] is True
        assert ev["steps_done"] == run.steps
        for which in ("best", "final"):
            held = ev[which]["held_out"]
            assert len(held["outcomes"]) == 4
            assert set(held["outcomes"]) <= {"success", "collision", "timeout"}
        assert "hard_cases" in ev["best"]
        rows = list(csv.DictReader(open(d / "validation.csv")))
        assert len(rows) == 2  # every 150 steps (at an episode end) and the final policy
        # The kept 'best' is the best validated policy: replaying it greedily on the validation
        # pairs (random start/goal although the spec says random_start_goal = false) gives the
        # best mean of validation.csv.
        policy = load_policy(d, "best")
        env = make_env({**run.env, "random_start_goal": True})
        returns, starts = [], []
        for seed in validation_seeds(3):
            obs, info = env.reset(seed=seed)
            starts.append(tuple(np.round(info["pose"][:2], 6)))
            total, done = 0.0, False
            while not done:
                obs, r, term, trunc, _ = env.step(policy(obs))
                total += float(r)
                done = term or trunc
            returns.append(total)
        assert np.mean(returns) == pytest.approx(max(float(r["mean"]) for r in rows), abs=1e-6)
        assert len(set(starts)) == 3  # three different random starts, not the default one


def test_main_modes_and_a_robot_study_reads_the_env_defaults(tmp_path):
    spec = SPEC.replace('part = "robotnav"', 'part = "robotnav"\nmethods = ["dqn"]\nseeds = [2]\n'
                        'main_modes = ["map"]')  # fmt: skip
    c = parse_spec(write(tmp_path, spec), results=tmp_path / "results")
    # the main runs use only main_modes
    assert [r.name for r in c.runs if r.group == "main"] == ["dqn-map-s2"]
    assert [r.mode for r in c.runs if r.group == "main"] == ["map"]
    bad = spec.replace('main_modes = ["map"]', "main_modes = []")
    with pytest.raises(ValueError, match=r"main_modes=\[\] must be a non-empty list"):
        parse_spec(write(tmp_path, bad))
    study = spec + '[[vary]]\nfactor = "map_size"\nenv_settings = { map_size = [7] }\n'
    c = parse_spec(write(tmp_path, study), results=tmp_path / "results")
    (f,) = c.factors
    # RobotNavEnv's own default map size (11), not None: the baseline is labelled by its value.
    assert f.baseline_setting == {"env.map_size": 11} and f.baseline_label == "11"
    assert "map_size=7-dqn-map-s2" in [r.name for r in c.runs]


def _fake_run(root, name, seed, outcomes, completed=True):
    from dqnlib.runs import save_json

    d = root / name
    d.mkdir(parents=True)
    save_json(d / "config.json", {"seed": seed, "completed": completed})
    held = {"outcomes": outcomes}
    save_json(d / "eval.json", {"best": {"held_out": held}, "final": {"held_out": held}})
    return d


def test_config_rates_pool_seeds_and_leave_out_unfinished_runs(tmp_path):
    from dqnlib.robotnav_eval import config_rates

    dirs = [
        _fake_run(tmp_path, "a-map-s0", 0, ["success"] * 9 + ["collision"]),
        _fake_run(tmp_path, "a-map-s1", 1, ["success"] * 7 + ["timeout"] * 3),
        _fake_run(tmp_path, "a-map-s2", 2, ["success"] * 10, completed=False),
        _fake_run(tmp_path, "b-map-s0", 0, ["collision"] * 4),
    ]
    a, b = config_rates(dirs)
    assert a["config"] == "a-map" and a["runs"] == ["a-map-s0", "a-map-s1"]
    assert a["left_out"] == ["a-map-s2"] and a["seeds"] == [0, 1]
    assert a["per_seed"] == [0.9, 0.7] and a["n"] == 20
    assert (a["success"], a["collision"], a["timeout"]) == (0.8, 0.05, 0.15)
    # Wilson 95 % for 16 of 20, worked by hand: centre (0.8 + 1.92/20) / 1.192,
    # half 1.96 * sqrt(0.16/20 + 3.84/1600) / 1.192.
    z = 1.959964
    centre = (0.8 + z * z / 40) / (1 + z * z / 20)
    half = z * np.sqrt(0.8 * 0.2 / 20 + z * z / 1600) / (1 + z * z / 20)
    assert a["success_ci"] == pytest.approx([centre - half, centre + half])
    assert b["success"] == 0.0 and b["collision"] == 1.0


class _TwoDoors(__import__("gymnasium").Env):
    """Action 0 reaches the goal (reward 0); action 1 fails but pays 10: one step each."""

    observation_space = __import__("gymnasium").spaces.Box(0, 1, (1,))
    action_space = __import__("gymnasium").spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(1, np.float32), {}

    def step(self, action):
        win = int(action) == 0
        return np.zeros(1, np.float32), 0.0 if win else 10.0, True, False, {"is_success": win}


def test_validation_can_select_by_success_then_return():
    from dqnlib.evaluate import Validation

    goal = lambda obs: np.array([1.0, 0.0])  # noqa: E731  (picks action 0: the goal)
    money = lambda obs: np.array([0.0, 1.0])  # noqa: E731  (picks action 1: 10 reward)
    by_return = Validation(_TwoDoors, [1, 2], every=1, gamma=0.9)
    by_success = Validation(_TwoDoors, [1, 2], every=1, gamma=0.9, select="success")
    assert by_return(money)["score"] > by_return(goal)["score"]
    assert by_success(goal)["score"] > by_success(money)["score"]
    r = by_success(goal)
    assert (r["success"], r["mean"]) == (1.0, 0.0)
    assert "success" in by_success.FIELDS and "success" not in by_return.FIELDS
    with pytest.raises(ValueError, match="select='goals' is not allowed"):
        Validation(_TwoDoors, [1], every=1, gamma=0.9, select="goals")


def test_robot_campaign_keeps_the_policy_with_most_validation_goals(tmp_path):
    spec = SPEC.replace("pairs = 3\n", 'pairs = 3\nselect = "success"\n')
    c = parse_spec(write(tmp_path, spec), results=tmp_path / "results")
    run = c.runs[0]
    assert run_campaign(c, log=lambda m: None, only=[run.name]) == 0
    d = c.run_dir(run)
    rows = list(csv.DictReader(open(d / "validation.csv")))
    assert "success" in rows[0]
    best = max(rows, key=lambda r: (float(r["success"]), float(r["mean"])))
    policy = load_policy(d, "best")
    env = make_env({**run.env, "random_start_goal": True})
    wins = []
    for seed in validation_seeds(3):
        obs, info = env.reset(seed=seed)
        done = False
        while not done:
            obs, _, term, trunc, info = env.step(policy(obs))
            done = term or trunc
        wins.append(bool(info["is_success"]))
    assert np.mean(wins) == pytest.approx(float(best["success"]))
    bad = spec.replace('select = "success"', 'select = "goals"')
    with pytest.raises(ValueError, match=r"select='goals' is not allowed: 'return'"):
        parse_spec(write(tmp_path, bad))


def test_a_misspelt_robot_env_key_fails_before_any_run_trains(tmp_path):
    c = parse_spec(write(tmp_path, SPEC.replace('actions = "creep"', 'actionz = "creep"')),
                   results=tmp_path / "results")  # fmt: skip
    with pytest.raises(ValueError, match=r"run obstacles-dqn-map-s1: env settings: .*actionz"):
        run_campaign(c, log=lambda m: None)
    assert not c.root.exists()  # the first run did not train


def test_unreachable_start_goal_distance_is_refused_at_construction():
    with pytest.raises(ValueError, match=r"min_start_goal_distance=100.0 m: no start/goal pair"):
        make_env({"name": "robotnav", "random_start_goal": True, "min_start_goal_distance": 100})
