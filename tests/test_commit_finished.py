"""scripts/commit_finished.py: the session-end commit of stopped runs cuts their logs to the
checkpoint step, so that the committed files describe exactly the state a resume starts from."""

import importlib.util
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
