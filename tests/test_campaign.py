"""The campaign runner: a spec, idempotent reruns, resume of a run cut off half-way."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import pytest

from dqnlib.campaign import parse_spec, run_campaign, run_state, summary, train_run
from dqnlib.runs import load_json

ROOT = Path(__file__).resolve().parents[1]

SPEC = """
name = "tiny"
env = "CartPole-v1"
steps = 300
methods = ["dqn", "double"]
seeds = [4]
checkpoint_every = 100
[dqn]
hidden = [16]
buffer_size = 2000
learning_starts = 64
batch_size = 16
eps_decay_steps = 200
target_update = 50
[modes.plain]
[validation]
every = 100
tracks = 2
[test]
per_kind = [3]
"""


def write(tmp_path, text=SPEC, name="spec.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def quiet(_m):
    pass


def test_spec_errors_name_the_value(tmp_path):
    with pytest.raises(ValueError, match="unknown method 'ddqn'; valid"):
        parse_spec(write(tmp_path, SPEC.replace('"double"]', '"ddqn"]')))
    with pytest.raises(ValueError, match=r"unknown keys \['stepz'\]"):
        parse_spec(write(tmp_path, SPEC.replace("steps = 300", "stepz = 300")))
    with pytest.raises(ValueError, match="gamma=1.5 is out of range"):
        parse_spec(write(tmp_path, SPEC.replace("[dqn]\n", "[dqn]\ngamma = 1.5\n")))
    with pytest.raises(ValueError, match="seeds=.*non-empty list of integers"):
        parse_spec(write(tmp_path, SPEC.replace("seeds = [4]", "seeds = []")))
    with pytest.raises(ValueError, match="not valid TOML"):
        parse_spec(write(tmp_path, SPEC + "\n[[["))
    with pytest.raises(FileNotFoundError, match="does not exist"):
        parse_spec(tmp_path / "nope.toml")


def test_runs_are_named_by_settings_seed_by_seed(tmp_path):
    text = SPEC.replace("seeds = [4]", "seeds = [4, 5]") + (
        '[[extra]]\nname = "long"\nmethods = ["dqn"]\nsteps = 400\n'
    )
    c = parse_spec(write(tmp_path, text), results=tmp_path / "results")
    names = [r.name for r in c.runs]
    # seed by seed, extras included: a campaign cut short has seed 4 of every cell
    assert names == [
        "dqn-plain-s4", "double-plain-s4", "long-dqn-plain-s4",
        "dqn-plain-s5", "double-plain-s5", "long-dqn-plain-s5",
    ]  # fmt: skip
    assert c.root == tmp_path / "results" / "CartPole-v1" / "tiny"
    assert c.runs[-1].steps == 400 and c.runs[-1].dqn["seed"] == 5


def test_campaign_runs_once_resumes_and_skips(tmp_path):
    c = parse_spec(write(tmp_path), results=tmp_path / "results")
    first = c.runs[0]
    # A run cut off half-way: train 150 of its 300 steps, as a killed session would leave it.
    half = type(first)(**{**first.__dict__, "steps": 150})
    train_run(c, half, log=quiet)
    meta = load_json(c.root / first.name / "config.json")
    assert meta["completed"] is True and meta["steps_done"] == 150  # complete for 150
    # The campaign (budget 300) resumes it: config.json's budget is now 300.
    assert run_state(c, first) == ("resume", "stopped at step 150 (budget)")
    assert run_campaign(c, log=quiet) == 0
    for r in c.runs:
        d = c.root / r.name
        meta = load_json(d / "config.json")
        assert meta["completed"] and meta["steps_done"] == 300 and meta["total_steps"] == 300
        ev = json.loads((d / "eval_6.json").read_text())
        assert len(ev["returns"]) == 6 and ev["chosen_by"] == "validation" and ev["completed"]
        with open(d / "validation.csv") as f:
            val = list(csv.DictReader(f))
        assert [int(v["steps"]) for v in val][-1] == 300
        assert all(float(v["q_start"]) == float(v["q_start"]) for v in val)  # logged, finite
        assert run_state(c, r) == ("done", "300 steps")
    stamp = (c.root / first.name / "episodes.csv").stat().st_mtime_ns
    assert run_campaign(c, log=quiet) == 0  # nothing left: nothing retrains
    assert (c.root / first.name / "episodes.csv").stat().st_mtime_ns == stamp
    assert "done: 2" in summary(c)
    # The totals line: frames from config.json, wall time from episodes.csv's last row.
    frames = wall = 0
    for r in c.runs:
        frames += load_json(c.root / r.name / "config.json")["frames_done"]
        with open(c.root / r.name / "episodes.csv") as f:
            wall += float(list(csv.DictReader(f))[-1]["wall_time"])
    assert frames == 600  # CartPole: one frame per step, 2 runs x 300
    line = summary(c).splitlines()[-1]
    assert line.startswith(f"  done runs: 2, {frames:,} env frames, {wall / 3600:.2f} h")
    assert line.endswith(f"{frames / wall:.0f} env frames/s")
    assert "left to train" not in summary(c)  # nothing left


def test_a_closed_run_is_evaluated_as_it_stopped_and_never_trained_again(tmp_path):
    why = "its checkpoint was lost"
    text = SPEC + f'[closed]\n"dqn-plain-s4" = "{why}"\n'
    c = parse_spec(write(tmp_path, text), results=tmp_path / "results")
    run = c.runs[0]
    assert c.closed == {run.name: why}
    assert run_state(c, run) == ("blocked", f"listed in [closed] ({why}) but "
                                 f"{c.root / run.name} holds no run")  # fmt: skip
    # Stopped at 150 of its 300 steps, then its checkpoint gone (a fresh checkout).
    train_run(c, type(run)(**{**run.__dict__, "steps": 150}), log=quiet)
    d = c.root / run.name
    (d / "checkpoint.pt").unlink()
    meta = load_json(d / "config.json") | {"completed": False, "stop_reason": "interrupted"}
    (d / "config.json").write_text(json.dumps(meta))
    rows = (d / "episodes.csv").read_text()
    at = f"closed at 150 of 300 steps: {why}"
    assert run_state(c, run) == ("evaluate", f"{at}; missing eval_6.json")
    assert run_campaign(c, log=quiet) == 0
    assert run_state(c, run) == ("done", at)
    assert (d / "episodes.csv").read_text() == rows  # not trained on, not restarted
    ev = json.loads((d / "eval_6.json").read_text())
    assert ev["completed"] is False and ev["steps_done"] == 150 and ev["total_steps"] == 150
    assert run_state(c, c.runs[1])[0] == "done"  # the other run trains as usual
    # Killed without a clean stop (no steps_done): nothing to evaluate, never restarted.
    del meta["steps_done"]
    (d / "config.json").write_text(json.dumps(meta))
    assert run_state(c, run)[0] == "blocked"
    with pytest.raises(ValueError, match=r"\[closed\]: unknown run 'dqn-plain-s9'; the runs"):
        parse_spec(write(tmp_path, SPEC + '[closed]\n"dqn-plain-s9" = "x"\n'))
    with pytest.raises(ValueError, match="dqn-plain-s4 needs a reason"):
        parse_spec(write(tmp_path, SPEC + '[closed]\n"dqn-plain-s4" = " "\n'))


def test_start_until_starts_no_training_after_it_but_still_evaluates(tmp_path, capsys):
    from datetime import datetime, timedelta

    from dqnlib import __main__ as cli

    c = parse_spec(write(tmp_path), results=tmp_path / "results")
    first, second = c.runs
    train_run(c, first, log=quiet)  # trained, not evaluated yet
    assert run_state(c, first)[0] == "evaluate"
    logs: list[str] = []
    past = datetime.now() - timedelta(minutes=1)
    assert run_campaign(c, start_until=past, log=logs.append) == 0
    assert run_state(c, first)[0] == "done"  # its evaluation ran
    assert run_state(c, second) == ("new", "")  # its training did not start
    assert any(f"{second.name}: not started, it is past --start-until" in m for m in logs)
    assert run_campaign(c, start_until=datetime.now() + timedelta(hours=1), log=quiet) == 0
    assert run_state(c, second)[0] == "done"
    rc = cli.main(["campaign", str(c.spec_path), "--results", str(tmp_path / "results"),
                   "--start-until", "25:99"])  # fmt: skip
    assert rc == 2 and "--start-until '25:99': want HH:MM" in capsys.readouterr().err


def test_status_estimates_the_frames_and_hours_left(tmp_path):
    """3 runs of 1000 agent steps at action repeat 4: one done (4000 frames in 2000 s of
    training = 2 frames/s), one stopped at 1000 of its 4000 frames, one not started, so
    3000 + 4000 = 7000 frames are left: 3500 s at 2 frames/s = 0.97 h."""
    from dqnlib.campaign import frames_left
    from dqnlib.runs import atomic_write_text

    spec = tmp_path / "c.toml"
    spec.write_text(
        'name = "eta"\nenv = "carracing"\nsteps = 1000\nmethods = ["dqn"]\nseeds = [0, 1, 2]\n'
        "[env_settings]\naction_repeat = 4\n[modes.discrete]\ncontinuous = false\n"
    )
    c = parse_spec(spec, results=tmp_path / "results")
    done, stopped, new = c.runs
    for run, frames, completed in ((done, 4000, True), (stopped, 1000, False)):
        d = c.run_dir(run)
        d.mkdir(parents=True)
        meta = {"completed": completed, "steps_done": frames // 4, "frames_done": frames}
        atomic_write_text(d / "config.json", json.dumps(meta))
    atomic_write_text(c.run_dir(done) / "episodes.csv", "episode,frames,wall_time\n0,4000,2000\n")
    for f in c.eval_files():
        atomic_write_text(c.run_dir(done) / f, "{}")
    assert [run_state(c, r)[0] for r in c.runs] == ["done", "resume", "new"]
    assert frames_left(c, [stopped, new]) == 7000
    # a run training now: its episodes.csv is ahead of its config.json
    atomic_write_text(
        c.run_dir(stopped) / "episodes.csv", "episode,steps,frames,wall_time\n0,300,1200,9\n"
    )
    assert frames_left(c, [stopped]) == 2800
    (c.run_dir(stopped) / "episodes.csv").unlink()
    assert summary(c).splitlines()[-1] == (
        "  left to train: 7,000 env frames, ~1.0 h at the rate of its own done runs on one "
        "worker "
        "(test evaluations not included)"
    )
    # --only: the named runs' rows and frames left, at the rate of the campaign's done runs
    one = summary(c, [new.name]).splitlines()
    assert one[0].startswith("campaign eta: 1 of 3 runs under") and len(one) == 5
    assert one[-1].startswith("  left to train: 4,000 env frames, ~0.6 h")  # 2000 s at 2 frames/s
    with pytest.raises(ValueError, match=r"unknown runs \['nope'\]"):
        summary(c, ["nope"])


def _rows(path, keys=("episode", "steps", "return", "length", "epsilon", "mean_loss")):
    with open(path) as f:
        return [tuple(r[k] for k in keys) for r in csv.DictReader(f)]


def test_save_replay_resumes_an_interrupted_run_exactly_and_cleans_up(tmp_path, monkeypatch):
    import gymnasium as gym

    import dqnlib.campaign.runner
    import dqnlib.envs

    class CtrlC(gym.Wrapper):  # Ctrl-C (or SIGTERM, which the CLI turns into it) at step 250
        n = 0

        def step(self, action):
            CtrlC.n += 1
            if CtrlC.n == 250:
                raise KeyboardInterrupt
            return self.env.step(action)

    ref = parse_spec(write(tmp_path), results=tmp_path / "ref")
    assert run_campaign(ref, log=quiet, save_replay=True) == 0
    make_env, built = dqnlib.envs.make_env, []

    def first_env_interrupts(cfg):  # the training env of the first run only: the second env
        env = make_env(cfg)  # built (the first is check_envs' one test build of the spec's env)
        built.append(env)
        return CtrlC(env) if len(built) == 2 else env

    c = parse_spec(write(tmp_path), results=tmp_path / "cut")
    for module in (dqnlib.envs, dqnlib.campaign.runner):  # check_envs' build, then training's
        monkeypatch.setattr(module, "make_env", first_env_interrupts)
    logs: list[str] = []
    assert run_campaign(c, log=logs.append, save_replay=True) == 1
    d = c.root / c.runs[0].name
    ck = torch_load(d / "checkpoint.pt")
    assert 100 <= ck["step"] < 250 and ck["replay_file"] and (d / ck["replay_file"]).exists()
    assert any(f"kept the checkpoint of step {ck['step']} with its replay" in m for m in logs)
    meta = load_json(d / "config.json")
    assert meta["completed"] is False and meta["steps_done"] == ck["step"]
    for module in (dqnlib.envs, dqnlib.campaign.runner):
        monkeypatch.setattr(module, "make_env", make_env)
    assert run_campaign(c, log=logs.append, save_replay=True) == 0
    assert any("replay restored" in m for m in logs)
    for r in c.runs:  # as if never interrupted, and no replay left once trained
        for name in ("episodes.csv", "validation.csv"):
            keys = ("steps", "mean", "q_start") if name == "validation.csv" else None
            got = _rows(c.root / r.name / name, *([keys] if keys else []))
            assert got == _rows(ref.root / r.name / name, *([keys] if keys else []))
        assert not list((c.root / r.name).glob("replay*.pt"))
        assert not list((ref.root / r.name).glob("replay*.pt"))


def torch_load(path):
    from dqnlib.runs import safe_load

    return safe_load(path)


@pytest.mark.parametrize(
    "spec",
    sorted((ROOT / "experiments").glob("*.toml")),
    ids=lambda p: p.name,
)
def test_every_committed_spec_parses(spec):
    # A study's baseline is checked against its campaign's frozen spec in results/ here too.
    c = parse_spec(spec, results=ROOT / "results")
    assert c.runs and len({r.name for r in c.runs}) == len(c.runs)


def test_jobs_runs_each_run_in_its_own_process(tmp_path):
    c = parse_spec(write(tmp_path), results=tmp_path / "results")
    assert run_campaign(c, jobs=2, log=quiet) == 0
    for r in c.runs:
        assert run_state(c, r) == ("done", "300 steps")
        meta = load_json(c.root / r.name / "config.json")
        assert meta["completed"] and meta["runtime"]["torch_threads"] == 1
    assert (c.root / "spec.toml").read_text() == (tmp_path / "spec.toml").read_text()


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_jobs_interrupted_starts_no_more_runs_and_children_save_checkpoints(tmp_path, sig):
    # Ctrl-C (a terminal's SIGINT to the parent) or a kill of the parent: the two runs that
    # train save their checkpoints and the two queued ones never start, as in a sequential run.
    import signal
    import subprocess
    import sys
    import time

    text = SPEC.replace("steps = 300", "steps = 200_000").replace("seeds = [4]", "seeds = [4, 5]")
    spec = write(tmp_path, text)
    c = parse_spec(spec, results=tmp_path / "results")
    assert len(c.runs) == 4
    cmd = [sys.executable, "-m", "dqnlib", "campaign", str(spec), "--jobs", "2",
           "--results", str(tmp_path / "results")]  # fmt: skip
    log = open(tmp_path / "out.txt", "w")  # a file, not a pipe nobody reads while it runs
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 240  # a safety net: both runs checkpoint within seconds
        while sum((c.root / r.name / "checkpoint.pt").exists() for r in c.runs) < 2:
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.1)
        proc.send_signal(getattr(signal, sig))
        proc.wait(timeout=60)  # it takes a second or two
    finally:
        if proc.poll() is None:
            proc.kill()
        subprocess.run(["pkill", "-f", str(spec)], check=False)  # no child outlives the test
        log.close()
    out = (tmp_path / "out.txt").read_text()
    assert proc.returncode == 1, out
    assert "interrupted: no further run starts" in out
    states = [run_state(c, r)[0] for r in c.runs]
    assert states == ["resume", "resume", "new", "new"], out
    for r in c.runs[:2]:
        meta = load_json(c.root / r.name / "config.json")
        assert meta["completed"] is False and 0 < meta["steps_done"] < 200_000
    assert not any((c.root / r.name).exists() for r in c.runs[2:])


@pytest.mark.parametrize("code", [1, 3, -9])
def test_jobs_a_child_that_fails_stops_new_starts(tmp_path, monkeypatch, code):
    # With two workers, the first child exits nonzero (a crash, a kill) while the second still
    # trains: the two queued runs never start, the second one ends normally, the campaign
    # returns 1 and says why. Children are faked: this tests the scheduling only.
    import time

    import dqnlib.campaign.runner as campaign_mod

    started = []

    class FakeChild:
        def __init__(self, cmd, **kw):
            assert kw.get("start_new_session") is True
            started.append(cmd[cmd.index("--only") + 1])
            self.code, self.secs = (code, 0.3) if len(started) == 1 else (0, 1.0)

        def wait(self):
            time.sleep(self.secs)
            return self.code

    monkeypatch.setattr(campaign_mod.subprocess, "Popen", FakeChild)
    text = SPEC.replace("seeds = [4]", "seeds = [4, 5]")
    c = parse_spec(write(tmp_path, text), results=tmp_path / "results")
    lines = []
    assert run_campaign(c, jobs=2, log=lines.append) == 1
    assert sorted(started) == sorted(r.name for r in c.runs[:2])
    assert f"{started[0]}: exited with code {code}; no further run starts" in lines
    assert not any("exited" in m for m in lines if started[1] in m)


def test_a_run_another_process_just_took_is_skipped_not_fatal(tmp_path):
    # Two campaign processes on one spec (a second worker): both may see a run as 'new' in the
    # moment between the first one's lock and its config.json. The second must skip it.
    from dqnlib.campaign import run_one
    from dqnlib.runs import lock_run_dir, unlock_run_dir

    c = parse_spec(write(tmp_path), results=tmp_path / "results")
    run = c.runs[0]
    fd = lock_run_dir(c.root / run.name)  # held as by the other process, no config.json yet
    try:
        assert run_state(c, run)[0] == "new"
        msgs = []
        assert run_one(c, run, log=msgs.append) == "skipped"
        assert msgs[-1] == f"{run.name}: another process started it first; skipped"
        assert not (c.root / run.name / "config.json").exists()
    finally:
        unlock_run_dir(fd)


def test_a_run_being_evaluated_by_another_worker_is_skipped(tmp_path, monkeypatch):
    """The test evaluation holds the run dir's lock: a second worker that sees the run in the
    'evaluate' state a moment before skips it instead of evaluating it twice."""
    import dqnlib.campaign.runner as C
    from dqnlib.runs import lock_run_dir, run_dir_is_locked, unlock_run_dir

    spec = tmp_path / "c.toml"
    spec.write_text('name = "lk"\nenv = "CartPole-v1"\nsteps = 10\nmethods = ["dqn"]\n'
                    'seeds = [0]\n')  # fmt: skip
    c = parse_spec(spec, results=tmp_path / "results")
    (run,) = c.runs
    calls = []
    monkeypatch.setattr(C, "run_state", lambda *a: ("evaluate", "missing eval.json"))
    monkeypatch.setattr(C, "evaluate_run", lambda *a, **k: calls.append(a))
    held = lock_run_dir(c.run_dir(run))  # "the other worker", evaluating it now
    try:
        assert C.run_one(c, run, log=quiet) == "skipped" and calls == []
    finally:
        unlock_run_dir(held)
    assert C.run_one(c, run, log=quiet) == "done" and len(calls) == 1
    assert not run_dir_is_locked(c.run_dir(run))  # released after the evaluation


MIN = 'name = "tiny"\nenv = "CartPole-v1"\nsteps = 300\nmethods = ["dqn"]\nseeds = [4]\n'


@pytest.mark.parametrize(
    "text, match",
    [
        (MIN + "dqn = 5\n", r"dqn = 5 must be a table of settings"),
        (MIN + "env_settings = [1, 2]\n", r"env_settings = \[1, 2\] must be a table"),
        (MIN + "validation = 5\n", r"validation = 5 must be a table"),
        (MIN + "extra = 5\n", r"extra must be a list of tables"),
        (MIN + "checkpoint_every = 0\n", r"checkpoint_every=0 must be an integer >= 1"),
        (MIN + "checkpoint_every = true\n", r"checkpoint_every=True must be an integer >= 1"),
        (MIN.replace("steps = 300", "steps = true"), r"steps=True must be an integer >= 1"),
        (MIN.replace('"CartPole-v1"', '"robotnv"'), r"env: unknown env 'robotnv'"),
        (MIN + 'part = "../.."\n', r"part='../..' must be a word"),
        (MIN + '[[extra]]\nname = "../../evil"\n', r"name='../../evil' must be a word"),
        (MIN + '[[extra]]\nname = "long"\nsteps = -5\n', r"extra 'long': steps=-5 must be an"),
        (MIN + '[[extra]]\nname = "long"\ndqn = 5\n', r"extra 'long': dqn = 5 must be a table"),
        (MIN + '[validation]\ntracks = "x"\n', r"\[validation\]: tracks='x' must be an integer"),
        (MIN + "[validation]\nevery = 0\n", r"\[validation\]: every=0 must be an integer >= 1"),
        (MIN + "[test]\nper_kind = [0]\n", r"per_kind=\[0\]: tracks per kind must be >= 1"),
    ],
)
def test_spec_values_of_the_wrong_type_fail_at_parse_naming_the_key(tmp_path, text, match):
    """Each of these used to fail deep inside (a TypeError naming neither key nor file), only
    when its run started, or not at all (a run folder outside the campaign's, a NaN test)."""
    with pytest.raises(ValueError, match=match):
        parse_spec(write(tmp_path, text), results=tmp_path / "results")


@pytest.mark.parametrize("mode", ["/../../escaped", "..", "", "a-b"])
def test_a_mode_name_that_is_not_a_path_part_fails_at_parse(tmp_path, mode):
    """A mode names its runs' folders (<method>-<mode>-s<seed>): one with a separator or '..'
    would put a run outside the campaign's dir, one with '-' would not parse back."""
    text = MIN + f'[modes."{mode}"]\n'
    spec = write(tmp_path, text)
    start = re.escape(f"{spec}: mode={mode!r} is not allowed: ")
    with pytest.raises(ValueError, match="^" + start):
        parse_spec(spec, results=tmp_path / "results")


def test_a_bad_env_setting_fails_before_any_run_trains(tmp_path):
    """The second run's env cannot be built: the campaign says so up front, naming the run,
    instead of training the first run for hours and failing when the second one starts."""
    text = MIN + '[[extra]]\nname = "bad"\nenv_settings = { polez = 1 }\n'
    c = parse_spec(write(tmp_path, text), results=tmp_path / "results")
    assert [r.name for r in c.runs] == ["dqn-default-s4", "bad-dqn-default-s4"]
    with pytest.raises(ValueError, match=r"run bad-dqn-default-s4: env settings: .*polez"):
        run_campaign(c, log=quiet)
    assert not c.root.exists()  # nothing trained, nothing written


def test_an_env_with_continuous_actions_fails_before_any_run_trains(tmp_path):
    c = parse_spec(write(tmp_path, MIN.replace("CartPole-v1", "Pendulum-v1")),
                   results=tmp_path / "results")  # fmt: skip
    with pytest.raises(ValueError, match=r"run dqn-default-s4: env settings: .*has Box actions"):
        run_campaign(c, log=quiet)
    assert not c.root.exists()


def test_the_test_evaluation_refuses_a_model_made_for_another_env(tmp_path):
    """A trained run whose spec now names another env (other spaces): the evaluation says
    which shapes differ instead of failing inside the net."""
    from dqnlib.campaign import evaluate_run
    from dqnlib.runs import CheckpointError

    text = MIN + 'part = "x"\n[dqn]\nhidden = [8]\nlearning_starts = 64\nbatch_size = 16\n'
    c = parse_spec(write(tmp_path, text), results=tmp_path / "results")
    train_run(c, c.runs[0], log=quiet)
    other = parse_spec(
        write(tmp_path, text.replace("CartPole-v1", "Acrobot-v1"), name="other.toml"),
        results=tmp_path / "results",
    )
    assert other.run_dir(other.runs[0]) == c.run_dir(c.runs[0])
    with pytest.raises(CheckpointError, match=r"\(4,\).*\(6,\)|\(6,\).*\(4,\)"):
        evaluate_run(other, other.runs[0], log=quiet)
