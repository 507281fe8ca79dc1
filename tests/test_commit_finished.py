"""scripts/commit_finished.py: the session-end commit of stopped runs cuts their logs to the
checkpoint step, so that the committed files describe exactly the state a resume starts from."""

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def commit_finished():
    path = ROOT / "scripts" / "commit_finished.py"
    spec = importlib.util.spec_from_file_location("commit_finished", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_cut_logs_keeps_rows_up_to_the_checkpoint(tmp_path, commit_finished):
    # the logs as the trainer writes them (csv's \r\n line ends)
    (tmp_path / "episodes.csv").write_bytes(
        b"episode,steps,frames,return\r\n0,40,160,1.5\r\n1,90,360,-3.0\r\n2,130,520,7.0\r\n"
    )
    (tmp_path / "validation.csv").write_bytes(
        b"steps,frames,mean\r\n50,200,10.0\r\n100,400,20.0\r\n"
    )
    changed = commit_finished.cut_logs(tmp_path, 90)
    assert changed == ["episodes.csv", "validation.csv"]
    # 90 is kept (the row of the episode that ended at the checkpoint step), 130 and 100 go
    assert (tmp_path / "episodes.csv").read_bytes() == (
        b"episode,steps,frames,return\r\n0,40,160,1.5\r\n1,90,360,-3.0\r\n"
    )
    assert (tmp_path / "validation.csv").read_bytes() == b"steps,frames,mean\r\n50,200,10.0\r\n"
    assert commit_finished.cut_logs(tmp_path, 90) == []  # idempotent: nothing left to cut


def test_cut_logs_without_logs_changes_nothing(tmp_path, commit_finished):
    assert commit_finished.cut_logs(tmp_path, 10) == []


def test_partial_and_every_are_exclusive(commit_finished, capsys):
    with pytest.raises(SystemExit):
        commit_finished.main(["experiments/part1_matrix.toml", "--partial", "--every", "60"])
    assert "--partial runs once" in capsys.readouterr().err


def test_a_stopped_runs_model_keeps_its_final_weights(tmp_path, commit_finished):
    import torch

    def big():  # 0.6 MB a policy: three of them pass SLIM_ABOVE
        return {"w": torch.zeros(300_000, dtype=torch.float16)}

    blob = {"weights": {"best": big(), "final": big(), "best_train": big()}}
    for partial, kept in ((True, ["best", "final"]), (False, ["best"])):
        path = tmp_path / f"model-{partial}.pt"
        torch.save(blob, path)
        commit_finished.slim_model(path, commit_finished.kept_policies(["best"], partial))
        assert sorted(torch.load(path)["weights"]) == kept


def test_drop_weights_records_the_removed_models_hash_and_policies(tmp_path, commit_finished):
    import hashlib
    import json

    import torch

    torch.save({"weights": {"best": {"w": torch.ones(3, dtype=torch.float16)}}},
               tmp_path / "model.pt")  # fmt: skip
    data = (tmp_path / "model.pt").read_bytes()
    record = commit_finished.drop_weights(tmp_path, "size")
    assert not (tmp_path / "model.pt").exists()
    info = json.loads(record.read_text())
    assert info["sha256"] == hashlib.sha256(data).hexdigest() and info["bytes"] == len(data)
    assert info["policies"] == ["best"] and info["why"] == "size"
    before = record.read_bytes()
    assert commit_finished.drop_weights(tmp_path, "other") == record  # a second call: unchanged
    assert record.read_bytes() == before
    record.unlink()
    with pytest.raises(FileNotFoundError, match="no model.pt"):
        commit_finished.drop_weights(tmp_path, "size")


def test_every_committed_run_ships_its_weights_or_the_record_of_their_removal():
    import json
    import subprocess

    root = Path(__file__).resolve().parents[1]
    files = set(subprocess.run(["git", "ls-files", "results"], cwd=root, capture_output=True,
                               text=True, check=True).stdout.split("\n"))  # fmt: skip
    runs = {f.rsplit("/", 1)[0] for f in files if f.endswith("/config.json")}
    assert runs
    for run in sorted(runs):
        has_model, has_record = f"{run}/model.pt" in files, f"{run}/model_removed.json" in files
        assert has_model != has_record, run
        if has_record:
            info = json.loads((root / run / "model_removed.json").read_text())
            assert "best" in info["policies"] and len(info["sha256"]) == 64, run


# --- --snapshot-every: a running run committed at its latest checkpoint, its files untouched ---


def _trained(run_dir: Path, steps: int = 300):
    """A CartPole run trained to ``steps`` with checkpoints every 100 and validation; then, as
    a trainer that goes on would leave it: config.json without the closing fields, and log
    rows past the checkpoint (which a resume would log again)."""
    import gymnasium as gym

    from dqnlib.config import preset
    from dqnlib.evaluate import Validation
    from dqnlib.train import train

    cfg = preset("dqn", hidden=(16,), buffer_size=2_000, learning_starts=64, batch_size=32,
                 target_update=100, eps_decay_steps=500, lr=1e-3, seed=3)  # fmt: skip
    val = Validation(lambda: gym.make("CartPole-v1"), [11], every=100, gamma=0.99)
    train(gym.make("CartPole-v1"), cfg, steps, run_dir, env_config={"name": "CartPole-v1"},
          progress=False, log=lambda *_: None, checkpoint_every=100, validation=val)  # fmt: skip
    meta = json.loads((run_dir / "config.json").read_text())
    step = meta["steps_done"]
    for k in ("completed", "stop_reason", "steps_done", "frames_done"):
        meta.pop(k)
    (run_dir / "config.json").write_text(json.dumps(meta, indent=2) + "\n")
    with open(run_dir / "episodes.csv", "a", newline="") as f:
        f.write(f"999,{step + 50},{step + 50},1.0,50,0.1,9.9,0.5,0\r\n")
    with open(run_dir / "validation.csv", "a", newline="") as f:
        f.write(f"{step + 60},{step + 60},1,1,1,0,0,0,9.9\r\n")
    return step


def test_a_snapshot_holds_the_checkpoints_state_and_resumes_from_there(tmp_path, commit_finished):
    import gymnasium as gym
    import torch

    from dqnlib import runs
    from dqnlib.agent import DQNAgent
    from dqnlib.config import DQNConfig
    from dqnlib.train import make_replay

    run_dir = tmp_path / "run"
    step = _trained(run_dir)
    before = {f.name: f.read_bytes() for f in run_dir.iterdir()}
    files = commit_finished.snapshot_files(run_dir, ["best"])
    assert {f.name: f.read_bytes() for f in run_dir.iterdir()} == before  # nothing touched
    assert sorted(files) == ["config.json", "episodes.csv", "model.pt", "validation.csv"]
    meta = json.loads(files["config.json"])
    ck = runs.safe_load(run_dir / "checkpoint.pt")
    assert (meta["steps_done"], meta["frames_done"]) == (ck["step"], ck["frames"]) == (step, step)
    assert meta["completed"] is False and meta["stop_reason"] == commit_finished.SNAPSHOT_REASON
    # the rows past the checkpoint are gone, the ones before it kept byte for byte
    assert before["episodes.csv"].startswith(files["episodes.csv"])
    assert f"{step + 50}".encode() not in files["episodes.csv"]
    assert f"{step + 60}".encode() not in files["validation.csv"]
    assert files["validation.csv"].count(b"\r\n") == 1 + step // 100  # header + one per 100
    # a fresh clone of the snapshot (no checkpoint.pt) continues at the checkpoint's step
    clone = tmp_path / "clone"
    clone.mkdir()
    for name, data in files.items():
        (clone / name).write_bytes(data)
    cfg = DQNConfig.from_dict(meta["dqn"])
    agent = DQNAgent((4,), 2, cfg)
    run = runs.TrainingRun(
        agent, make_replay(gym.make("CartPole-v1"), cfg, agent.device), cfg, 400, clone,
        resume=True, env_config={"name": "CartPole-v1"}, obs_shape=(4,), n_actions=2,
        window=20, stop_at=None, max_episodes=None, checkpoint_every=100, save_replay=False,
        log=lambda *_: None,
    )  # fmt: skip
    run.close()
    assert run.step == step
    for k, v in ck["agent"]["online"].items():  # the checkpoint's weights, in float16
        assert torch.equal(agent.online.state_dict()[k], v.half().float())


def test_no_snapshot_without_a_checkpoint_or_with_a_model_of_another_step(
    tmp_path, commit_finished
):
    import torch

    from dqnlib import runs

    run_dir = tmp_path / "run"
    _trained(run_dir, steps=200)
    ck = runs.safe_load(run_dir / "checkpoint.pt")
    first = next(iter(ck["agent"]["online"]))
    ck["agent"]["online"][first] = ck["agent"]["online"][first] + 1.0  # a newer checkpoint
    torch.save(ck, run_dir / "checkpoint.pt")
    assert commit_finished.snapshot_files(run_dir, ["best"]) is None  # model.pt lags: later
    (run_dir / "checkpoint.pt").unlink()
    assert commit_finished.snapshot_files(run_dir, ["best"]) is None  # none yet


def _scratch_git(repo: Path):
    """``git init`` in ``repo`` (made if missing) with a committer set; returns g(*args) -> the
    stdout of git run there (raising on failure)."""
    import subprocess

    repo.mkdir(parents=True, exist_ok=True)

    def g(*args):
        return subprocess.run(["git", *args], cwd=repo, capture_output=True, text=True,
                              check=True).stdout  # fmt: skip

    g("init", "-q")
    g("config", "user.email", "t@t")
    g("config", "user.name", "t")
    return g


TINY_SPEC = """
name = "tiny"
env = "carracing"
steps = 400
methods = ["dqn"]
seeds = [0]
[modes.discrete]
continuous = false
"""


def test_snapshot_commits_the_running_run_into_git_and_leaves_its_files(
    tmp_path, commit_finished, monkeypatch, capsys
):
    """In a scratch repository: the snapshot commit holds the checkpoint's state, the work
    tree keeps the trainer's files (shown modified), nothing stays staged, and a second pass
    with no new checkpoint commits nothing."""
    import subprocess
    import sys

    repo = tmp_path / "repo"
    g = _scratch_git(repo)
    (repo / "experiments").mkdir()
    (repo / "experiments" / "tiny.toml").write_text(TINY_SPEC)
    (repo / ".gitignore").write_text("checkpoint.pt\n.lock\n")
    g("add", "-A")
    g("commit", "-qm", "spec")
    run_dir = repo / "results" / "carracing" / "tiny" / "dqn-discrete-s0"
    step = _trained(run_dir)
    (run_dir.parent / "spec.toml").write_text(TINY_SPEC)  # as the campaign's prepare() does
    before = {f.name: f.read_bytes() for f in run_dir.iterdir() if f.name != ".lock"}
    holder = subprocess.Popen(  # the trainer's lock, held by another process
        [sys.executable, "-c", "import sys, time; from dqnlib.runs import lock_run_dir; "
         f"lock_run_dir({str(run_dir)!r}); print('held', flush=True); time.sleep(60)"],
        stdout=subprocess.PIPE, text=True, cwd=ROOT,
    )  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "held"
        monkeypatch.setattr(commit_finished, "ROOT", repo)
        built = []
        head = g("rev-parse", "HEAD")
        # a failed rebuild: no snapshot, nothing left staged, and the message says so
        monkeypatch.setattr(commit_finished, "rebuild_report", lambda: "typst: boom")
        assert commit_finished.snapshot("experiments/tiny.toml", ["best"]) == []
        assert g("rev-parse", "HEAD") == head and g("diff", "--cached", "--name-only") == ""
        err = capsys.readouterr().err
        assert "no snapshot committed: report rebuild failed: typst: boom" in err
        monkeypatch.setattr(commit_finished, "rebuild_report", lambda: built.append(1))
        # a rebuilt report over the page limit: no snapshot, nothing left staged
        monkeypatch.setattr(commit_finished, "report_overflow", lambda: "16 pages (limit 15)")
        assert commit_finished.snapshot("experiments/tiny.toml", ["best"]) == []
        assert g("rev-parse", "HEAD") == head and g("diff", "--cached", "--name-only") == ""
        err = capsys.readouterr().err
        assert "no snapshot committed: 16 pages (limit 15)" in err and "rebuild failed" not in err
        monkeypatch.setattr(commit_finished, "report_overflow", lambda: None)
        built.clear()
        labels = commit_finished.snapshot("experiments/tiny.toml", ["best"])
        assert labels == [f"dqn-discrete-s0 at {step:,} of 400 steps"] and built == [1]
        rel = "results/carracing/tiny/dqn-discrete-s0"
        meta = json.loads(g("show", f"HEAD:{rel}/config.json"))
        assert meta["steps_done"] == step and meta["completed"] is False
        assert f"{step + 50}," not in g("show", f"HEAD:{rel}/episodes.csv")
        after = {f.name: f.read_bytes() for f in run_dir.iterdir()}
        assert {k: v for k, v in after.items() if k != ".lock"} == before  # the holder's pid
        assert g("diff", "--cached", "--name-only") == ""
        modified = g("status", "--porcelain").splitlines()
        assert f" M {rel}/config.json" in modified and f" M {rel}/episodes.csv" in modified
        assert commit_finished.snapshot("experiments/tiny.toml", ["best"]) == []
        assert "snapshot of running runs" in g("log", "-1", "--format=%s")
        # the frozen spec (the campaign writes it beside the runs) went in with the snapshot
        assert g("show", "HEAD:results/carracing/tiny/spec.toml") == TINY_SPEC
    finally:
        holder.kill()
        holder.wait()
    # the lock gone, the run is not running: no snapshot of it
    assert commit_finished.snapshot("experiments/tiny.toml", ["best"]) == []


def test_snapshot_every_is_checked(commit_finished, capsys):
    for args in (["--partial", "--snapshot-every", "60"], ["--snapshot-every", "-1"]):
        with pytest.raises(SystemExit):
            commit_finished.main(["experiments/part1_matrix.toml", *args])
    err = capsys.readouterr().err
    assert "--snapshot-every is for running ones" in err and "not -1" in err


README_HEAD = """# Title
old prose
<!-- results-table:begin (generated; do not edit) -->
| run | 1 |
<!-- results-table:end -->
middle
<!-- run-times:begin (generated) -->
- 10 s
<!-- run-times:end -->
"""


def test_readme_for_commit_takes_heads_prose_and_the_rebuilt_blocks(commit_finished):
    built = (
        README_HEAD.replace("old prose", "new prose, not committed")
        .replace("| run | 1 |", "| run | 1 |\n| run | 2 |")
        .replace("- 10 s", "- 12 s")
    )
    want = README_HEAD.replace("| run | 1 |", "| run | 1 |\n| run | 2 |").replace(
        "- 10 s", "- 12 s")  # fmt: skip
    assert commit_finished.readme_for_commit(README_HEAD, built) == want
    # a block the rebuilt file lacks stays as HEAD has it; text without blocks is unchanged
    no_times = built.split("middle")[0]
    assert commit_finished.readme_for_commit(README_HEAD, no_times) == want.replace(
        "- 12 s", "- 10 s")  # fmt: skip
    assert commit_finished.readme_for_commit("plain\n", built) == "plain\n"


def test_commit_paths_commits_only_its_paths_and_heads_readme_prose(
    tmp_path, commit_finished, monkeypatch
):
    """In a scratch repository: an uncommitted README prose edit, a staged unrelated file and
    another modified file stay out of the commit; the named paths (one deleted) and a blob go
    in; the index then holds the new HEAD at those paths and keeps the unrelated staging."""
    repo = tmp_path / "repo"
    g = _scratch_git(repo)
    (repo / "README.md").write_text(README_HEAD)
    for name in ("run.csv", "gone.pt", "other.txt", "staged.txt"):
        (repo / name).write_text(f"{name} v1\n")
    g("add", "-A")
    g("commit", "-qm", "start")
    base = g("rev-parse", "HEAD").strip()
    (repo / "README.md").write_text(
        README_HEAD.replace("old prose", "draft prose").replace("| run | 1 |", "| run | 9 |")
    )
    (repo / "run.csv").write_text("run.csv v2\n")
    (repo / "gone.pt").unlink()
    (repo / "other.txt").write_text("other v2\n")
    (repo / "staged.txt").write_text("staged v2\n")
    g("add", "staged.txt")
    (repo / "blob").mkdir()
    (repo / "blob" / "model.pt").write_text("the trainer's newer file\n")  # as a snapshot's
    monkeypatch.setattr(commit_finished, "ROOT", repo)
    assert commit_finished.commit_paths(
        "results: test", ["run.csv", "gone.pt", "README.md"], {"blob/model.pt": b"w"}
    )
    assert g("rev-parse", "HEAD~1").strip() == base
    assert g("log", "-1", "--format=%s").strip() == "results: test"
    assert sorted(g("diff", "--name-status", "HEAD~1", "HEAD").splitlines()) == [
        "A\tblob/model.pt", "D\tgone.pt", "M\tREADME.md", "M\trun.csv"]  # fmt: skip
    assert g("show", "HEAD:README.md") == README_HEAD.replace("| run | 1 |", "| run | 9 |")
    assert g("show", "HEAD:run.csv") == "run.csv v2\n"
    assert "draft prose" in (repo / "README.md").read_text()  # the work tree keeps the edit
    assert g("diff", "--cached", "--name-only").split() == ["staged.txt"]
    assert sorted(g("status", "--porcelain").splitlines()) == [
        " M README.md", " M blob/model.pt", " M other.txt", "M  staged.txt"]  # fmt: skip
    # nothing new to commit: False, and HEAD stays
    head = g("rev-parse", "HEAD")
    assert not commit_finished.commit_paths("again", ["run.csv"], {"blob/model.pt": b"w"})
    assert g("rev-parse", "HEAD") == head
    # a path neither on disk nor in HEAD: False with git's reason, no crash, HEAD stays
    (repo / "other.txt").write_text("other v3\n")
    assert not commit_finished.commit_paths("bad", ["other.txt", "never.txt"])
    assert g("rev-parse", "HEAD") == head


def test_results_commits_wait_while_the_reports_inputs_hold_edits(
    tmp_path, commit_finished, monkeypatch, capsys
):
    """build_report reads report.typ (and the specs, the timing records) from the work tree: a
    snapshot or a finished run's commit made while one is edited would carry that edit into
    the committed report.pdf. Both wait, naming the file, and go on once it is committed."""
    repo = tmp_path / "repo"
    g = _scratch_git(repo)
    (repo / "experiments").mkdir()
    (repo / "experiments" / "tiny.toml").write_text(TINY_SPEC)
    (repo / "report").mkdir()
    (repo / "report" / "report.typ").write_text("= Report\n")
    g("add", "-A")
    g("commit", "-qm", "start")
    monkeypatch.setattr(commit_finished, "ROOT", repo)
    assert commit_finished.edited_report_inputs() == []
    (repo / "report" / "report.typ").write_text("= Report, edited\n")
    (repo / "experiments" / "new.toml").write_text(TINY_SPEC)  # untracked counts too
    assert sorted(commit_finished.edited_report_inputs()) == [
        "experiments/new.toml",
        "report/report.typ",
    ]
    assert commit_finished.snapshot("experiments/tiny.toml", ["best"]) == []
    assert "snapshot waits" in capsys.readouterr().err
    # a finished run: its state is 'done' (monkeypatched), its files are not committed yet
    run_dir = repo / "results" / "carracing" / "tiny" / "dqn-discrete-s0"
    run_dir.mkdir(parents=True)
    (run_dir / "config.json").write_text("{}")
    (run_dir / "model.pt").write_bytes(b"small")  # under SLIM_ABOVE: left as it is
    monkeypatch.setattr(commit_finished, "run_state", lambda campaign, run: ("done",))
    built = []
    monkeypatch.setattr(commit_finished, "rebuild_report", lambda: built.append(1))
    assert commit_finished.once("experiments/tiny.toml", ["best"]) == []
    err = capsys.readouterr().err
    assert "commit of dqn-discrete-s0 waits" in err and "report/report.typ" in err
    assert built == [] and "start" in g("log", "-1", "--format=%s")
    g("add", "-A", "--", "report", "experiments")
    g("commit", "-qm", "the edits")
    assert commit_finished.once("experiments/tiny.toml", ["best"]) == ["dqn-discrete-s0"]
    assert built == [1] and "dqn-discrete-s0" in g("log", "-1", "--format=%s")


def test_report_overflow_counts_the_rebuilt_pdfs_pages(tmp_path, commit_finished, monkeypatch):
    """report_overflow: None at 15 pages or without a PDF, the count and limit above it."""
    from pypdf import PdfWriter

    monkeypatch.setattr(commit_finished, "ROOT", tmp_path)
    assert commit_finished.report_overflow() is None
    (tmp_path / "report").mkdir()
    for pages, want in ((15, None), (16, "report/report.pdf takes 16 pages (limit 15)")):
        w = PdfWriter()
        for _ in range(pages):
            w.add_blank_page(100, 100)
        w.write(tmp_path / "report" / "report.pdf")
        got = commit_finished.report_overflow()
        assert got is None if want is None else got.startswith(want)


TWO_SPEC = TINY_SPEC.replace("seeds = [0]", "seeds = [0, 1]")


def _run_files(run_dir: Path, meta: dict, steps: list[int], evaluated: bool) -> None:
    """A run dir as training and its evaluation leave it, with the local files that are never
    committed (checkpoint, replay, lock) and a user's note beside them."""
    run_dir.mkdir(parents=True)
    (run_dir / "config.json").write_text(json.dumps(meta))
    rows = "".join(f"{i},{s},{s},1.0,{s},0.1,1.0,0.5,0\r\n" for i, s in enumerate(steps))
    (run_dir / "episodes.csv").write_text(
        "episode,steps,frames,return,length,epsilon,wall_time,mean_loss,early_stop\r\n" + rows,
        newline="",
    )
    (run_dir / "validation.csv").write_text(
        "steps,frames,mean\r\n" + "".join(f"{s},{s},1.0\r\n" for s in steps), newline=""
    )
    (run_dir / "model.pt").write_bytes(b"small weights")  # under SLIM_ABOVE: as it is
    if evaluated:
        (run_dir / "eval.json").write_text('{"mean": 1.0}')  # written before records existed
    for name in ("checkpoint.pt", "replay-1-ab.pt", ".lock", "notes.txt"):
        (run_dir / name).write_bytes(b"local")
    (run_dir / "replay_chunks").mkdir()
    (run_dir / "replay_chunks" / "c.npy").write_bytes(b"local")


def test_once_commits_finished_and_stopped_runs_in_a_scratch_clone(
    tmp_path, commit_finished, monkeypatch, capsys
):
    """In a clone of a scratch repository, with the real run states: a finished run goes in
    with exactly its small files and the frozen spec (checkpoint, replay, lock and a user's
    note stay out and on disk); a second pass commits nothing; ``--partial`` commits a stopped
    run with its logs cut to its checkpoint step. Nothing is pushed to the origin."""
    import subprocess

    origin = tmp_path / "origin"
    g0 = _scratch_git(origin)
    (origin / "experiments").mkdir()
    (origin / "experiments" / "tiny.toml").write_text(TWO_SPEC)
    (origin / ".gitignore").write_text(
        "results/**/checkpoint.pt\nresults/**/replay*.pt\nresults/**/replay_chunks/\n"
        "results/**/.lock\n"
    )
    g0("add", "-A")
    g0("commit", "-qm", "spec")
    origin_head = g0("rev-parse", "HEAD")
    repo = tmp_path / "clone"
    subprocess.run(["git", "clone", "-q", str(origin), str(repo)], check=True)

    def g(*args):
        return subprocess.run(["git", *args], cwd=repo, capture_output=True, text=True,
                              check=True).stdout  # fmt: skip

    g("config", "user.email", "t@t")
    g("config", "user.name", "t")
    root = repo / "results" / "carracing" / "tiny"
    finished, stopped = root / "dqn-discrete-s0", root / "dqn-discrete-s1"
    _run_files(finished, {"completed": True, "steps_done": 400, "frames_done": 400,
                          "total_steps": 400}, [100, 200, 400], evaluated=True)  # fmt: skip
    _run_files(stopped, {"completed": False, "steps_done": 200, "frames_done": 200,
                         "stop_reason": "interrupted", "total_steps": 400},
               [100, 200, 300], evaluated=False)  # fmt: skip
    (root / "spec.toml").write_text(TWO_SPEC)  # as the campaign's prepare() writes it
    local = {p: p.read_bytes() for d in (finished, stopped) for p in d.rglob("*") if p.is_file()}
    monkeypatch.setattr(commit_finished, "ROOT", repo)
    monkeypatch.setattr(commit_finished, "rebuild_report", lambda: None)
    monkeypatch.setattr(commit_finished, "report_overflow", lambda: None)

    assert commit_finished.once("experiments/tiny.toml", ["best"]) == ["dqn-discrete-s0"]
    rel = "results/carracing/tiny/dqn-discrete-s0"
    small = ("config.json", "episodes.csv", "eval.json", "model.pt", "validation.csv")
    assert sorted(g("show", "--name-only", "--format=", "HEAD").split()) == [
        *(f"{rel}/{f}" for f in small), "results/carracing/tiny/spec.toml"]  # fmt: skip
    assert "tiny/dqn-discrete-s0 (completed)" in g("log", "-1", "--format=%s")
    assert g("diff", "--cached", "--name-only") == ""
    assert {p: p.read_bytes() for p in local} == local  # every local file kept as it was
    assert commit_finished.once("experiments/tiny.toml", ["best"]) == []  # committed already

    assert commit_finished.once("experiments/tiny.toml", ["best"], partial=True) == [
        "dqn-discrete-s1"
    ]
    rel = "results/carracing/tiny/dqn-discrete-s1"
    assert "dqn-discrete-s1 at 200 of 400 steps (interrupted)" in g("log", "-1", "--format=%s")
    assert [ln.split(",")[1] for ln in g("show", f"HEAD:{rel}/episodes.csv").splitlines()[1:]] == [
        "100", "200"]  # fmt: skip
    assert g("show", f"HEAD:{rel}/validation.csv").splitlines()[1:] == [
        "100,100,1.0",
        "200,200,1.0",
    ]
    local_only = ("checkpoint.pt", ".lock", "notes.txt", "c.npy", "ab.pt")
    assert not [f for f in g("ls-files").split() if f.endswith(local_only)]
    # the cut logs are what went in; the user's note stays untracked
    assert g("status", "--porcelain", "--", rel) == f"?? {rel}/notes.txt\n"
    assert g0("rev-parse", "HEAD") == origin_head  # nothing pushed
    capsys.readouterr()
