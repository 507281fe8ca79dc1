"""The replay saved with a checkpoint in content-addressed chunks (dqnlib.runs.save_replay_state):
it loads back to the same buffer, a second save writes only the chunks whose rows changed, a
resumed run continues exactly as from a replay saved whole, and a damaged chunk is refused."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from test_train import PIXEL_CFG, pixels_env, run, small

from dqnlib import runs
from dqnlib.replay import FrameReplayBuffer
from dqnlib.runs import (
    REPLAY_CHUNKS,
    CheckpointError,
    load_replay_state,
    replay_chunks_of,
    safe_load,
    save_replay_state,
)


def filled(n: int, start: int = 0, buf: FrameReplayBuffer | None = None) -> FrameReplayBuffer:
    """A frame buffer (8x8 frames, stack 2, capacity 200) after ``n`` more steps of episodes of
    5 steps whose frames hold the step number."""
    buf = buf or FrameReplayBuffer(200, (8, 8), stack=2, seed=0)
    f = lambda v: np.full((8, 8), v % 251, np.uint8)  # noqa: E731
    obs = np.stack([f(start)] * 2)
    for t in range(start, start + n):
        if (t - start) % 5 == 0:
            obs = np.stack([f(t)] * 2)
        nxt = np.stack([obs[-1], f(t + 1)])
        buf.add(obs, t % 3, 1.0, nxt, terminated=(t - start) % 5 == 4, truncated=False)
        obs = nxt
    return buf


def test_a_chunked_replay_loads_back_to_the_same_buffer(tmp_path, monkeypatch):
    monkeypatch.setattr(runs.replay_state, "CHUNK_BYTES", 640)  # 10 frames of 64 bytes per chunk
    a = filled(137)
    save_replay_state(a.state_dict(copy=False), tmp_path, "replay-1.pt")
    chunks = replay_chunks_of(tmp_path / "replay-1.pt")
    frames = safe_load(tmp_path / "replay-1.pt")["frames"]["__chunks__"]
    assert len(frames) == -(-a.n_frames // 10)  # ceil(215 / 10) chunks for the frame ring
    assert set(p.name for p in (tmp_path / REPLAY_CHUNKS).iterdir()) == chunks
    b = FrameReplayBuffer(200, (8, 8), stack=2)
    b.load_state_dict(load_replay_state(tmp_path, "replay-1.pt"))
    for k, v in a.state_dict().items():
        got = b.state_dict()[k]
        assert np.array_equal(got, v) if isinstance(v, np.ndarray) else got == v, k
    sa, sb = a.sample(16), b.sample(16)  # the same rng state: the same batch
    assert torch.equal(sa.obs, sb.obs) and torch.equal(sa.next_obs, sb.next_obs)


def test_a_second_save_writes_only_the_chunks_whose_rows_changed(tmp_path, monkeypatch):
    monkeypatch.setattr(runs.replay_state, "CHUNK_BYTES", 640)
    buf = filled(137)
    before = buf.frames.copy()
    save_replay_state(buf.state_dict(copy=False), tmp_path, "replay-1.pt")
    first = safe_load(tmp_path / "replay-1.pt")["frames"]["__chunks__"]
    filled(12, start=137, buf=buf)  # 12 steps in 3 episodes: 14 frames written
    changed_rows = np.flatnonzero((buf.frames != before).reshape(len(before), -1).any(axis=1))
    assert 0 < len(changed_rows) <= 15
    save_replay_state(buf.state_dict(copy=False), tmp_path, "replay-2.pt")
    second = safe_load(tmp_path / "replay-2.pt")["frames"]["__chunks__"]
    differ = {i for i, (x, y) in enumerate(zip(first, second, strict=True)) if x != y}
    assert differ == {int(r) // 10 for r in changed_rows}  # by the rows, not by the hashes
    on_disk = {p.name for p in (tmp_path / REPLAY_CHUNKS).iterdir()}
    assert on_disk == replay_chunks_of(tmp_path / "replay-1.pt") | replay_chunks_of(
        tmp_path / "replay-2.pt"
    )


def test_a_run_resumed_from_chunks_goes_on_exactly_as_from_a_whole_replay(tmp_path, monkeypatch):
    # 28 steps (4 episodes of 7) end at an episode boundary: the replay is saved and restored.
    cfg = small(**PIXEL_CFG)
    finals = {}
    for name, chunk_bytes in (("whole", 1 << 40), ("chunked", 64)):
        monkeypatch.setattr(runs.replay_state, "CHUNK_BYTES", chunk_bytes)
        d = tmp_path / name
        run(d, 28, cfg, env=pixels_env(), save_replay=True)
        ck = safe_load(d / "checkpoint.pt")
        named = replay_chunks_of(d / ck["replay_file"])
        assert bool(named) is (name == "chunked")
        if named:  # only the chunks the kept replay file names are on disk
            assert {p.name for p in (d / REPLAY_CHUNKS).iterdir()} == named
        logs: list[str] = []
        run(d, 60, cfg, env=pixels_env(), save_replay=True, logs=logs, resume=True)
        assert any("replay restored (28)" in m for m in logs)
        ck = safe_load(d / "checkpoint.pt")
        finals[name] = ck["agent"]["online"]
        # 60 ends mid-episode: no replay kept, and none of its chunks either
        assert ck["replay_file"] is None and not (d / REPLAY_CHUNKS).exists()
    for k, v in finals["whole"].items():
        assert torch.equal(finals["chunked"][k], v), k


def test_a_damaged_chunk_is_refused_with_the_file_named(tmp_path, monkeypatch):
    monkeypatch.setattr(runs.replay_state, "CHUNK_BYTES", 640)
    save_replay_state(filled(60).state_dict(copy=False), tmp_path, "replay-1.pt")
    victim = sorted((tmp_path / REPLAY_CHUNKS).iterdir())[0]
    arr = np.load(victim)
    arr.flat[0] ^= 1
    np.save(victim, arr)  # a valid .npy, the wrong content for its name
    with pytest.raises(CheckpointError, match=victim.name):
        load_replay_state(tmp_path, "replay-1.pt")
    victim.unlink()
    with pytest.raises(CheckpointError, match=victim.name):
        load_replay_state(tmp_path, "replay-1.pt")
