"""The training loop: one loop for CarRacing, the robot env, CartPole and the notebooks.

``train`` interacts with a Gymnasium env, fills replay, updates every ``train_every`` steps once
``learning_starts`` transitions are stored, syncs the target, logs each episode, checkpoints, and
resumes. Ctrl-C saves a checkpoint and returns the log so far.
"""

from __future__ import annotations

import json
import math
import random
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from tqdm.auto import tqdm

from .agent import DQNAgent
from .config import DQNConfig
from .replay import FrameReplayBuffer, ReplayBuffer
from .runs import (
    CheckpointError,
    append_episodes,
    atomic_torch_save,
    from_torch_tree,
    half_state,
    load_into,
    load_json,
    read_episodes,
    safe_load,
    save_json,
    save_model,
    to_torch_tree,
    truncate_episodes,
    versions,
)

TRAIN_SEED_STRIDE = 100_000
"""Training episode e of seed s resets with seed s * TRAIN_SEED_STRIDE + e (evaluation seeds start
at 10**9, so the two never meet)."""


def episode_seed(seed: int, episode: int) -> int:
    """The reset seed of training episode ``episode``: reproducible and resumable."""
    return seed * TRAIN_SEED_STRIDE + episode


@dataclass
class TrainResult:
    """What ``train`` returns: the episode log (all episodes of the run, resumed ones included)."""

    episodes: list[dict[str, float]]
    stop_reason: str
    steps: int
    frames: int
    run_dir: Path | None = None
    agent: DQNAgent | None = field(default=None, repr=False)

    def returns(self) -> np.ndarray:
        return np.array([e["return"] for e in self.episodes])


def find_frame_stack(env: gym.Env) -> gym.wrappers.FrameStackObservation | None:
    """The outermost observation wrapper if it is Gymnasium's FrameStackObservation, else None."""
    e = env
    while isinstance(e, gym.Wrapper):
        if isinstance(e, gym.wrappers.FrameStackObservation):
            return e
        if isinstance(e, gym.ObservationWrapper):
            return None  # something rewrites the stacked frames: store observations whole
        e = e.env
    return None


def make_replay(env: gym.Env, config: DQNConfig, device: torch.device):
    """A frame-sharing buffer behind a uint8 FrameStackObservation, else a plain ring."""
    space = env.observation_space
    seed = config.seed + 1
    if find_frame_stack(env) is not None and space.dtype == np.uint8:
        return FrameReplayBuffer(
            config.buffer_size, tuple(space.shape[1:]), space.shape[0], device=device, seed=seed
        )
    return ReplayBuffer(
        config.buffer_size, tuple(space.shape), space.dtype, device=device, seed=seed
    )


def _rng_states() -> dict[str, Any]:
    states = {"python": random.getstate(), "torch": torch.get_rng_state()}
    if torch.cuda.is_available():
        states["cuda"] = torch.cuda.get_rng_state_all()
    return states


def _set_rng_states(states: dict[str, Any]) -> None:
    v, internal, gauss = states["python"]
    random.setstate((v, tuple(internal), gauss))
    torch.set_rng_state(states["torch"])
    if "cuda" in states and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(states["cuda"])


def train(
    env: gym.Env,
    config: DQNConfig,
    total_steps: int,
    run_dir: str | Path | None = None,
    *,
    resume: bool = False,
    env_config: dict[str, Any] | None = None,
    stop_at: float | None = None,
    window: int = 20,
    max_episodes: int | None = None,
    checkpoint_every: int = 10_000,
    save_replay: bool = False,
    progress: bool = True,
    device: torch.device | str | None = None,
    log=print,
) -> TrainResult:
    """Train a DQN-family agent on ``env`` for ``total_steps`` agent steps.

    Args:
        env: a Gymnasium env with a Discrete action space.
        config: hyperparameters (the method is ``config.double`` / ``config.dueling``).
        total_steps: budget in agent steps (decisions; with action repeat K, ~K env frames each).
        run_dir: where config.json, episodes.csv, checkpoint.pt and model.pt go (None: nothing
            is written).
        resume: continue the run in ``run_dir`` from its checkpoint: same step counter, epsilon and
            RNG states; episodes.csv is appended to. The config must equal the saved one.
        env_config: the env settings, saved in config.json (so ``eval`` can rebuild the env).
        stop_at: stop early once the mean return of the last ``window`` episodes exceeds this.
        window: episodes in the rolling mean (the brief's 20).
        max_episodes: stop after this many episodes in total.
        checkpoint_every: agent steps between checkpoints (taken at the next episode end).
        save_replay: also save the replay buffer with each checkpoint (can be GBs).
        progress: show a tqdm bar with the rolling mean.
        device: torch device; default CUDA when present.
        log: where messages go (e.g. ``print`` or ``logging.info``).
    """
    if not isinstance(env.action_space, gym.spaces.Discrete):
        raise TypeError(f"DQN needs a Discrete action space, got {env.action_space}")
    if not (isinstance(total_steps, int) and total_steps >= 1):
        raise ValueError(f"total_steps={total_steps!r} must be an integer >= 1")
    c = config
    run_dir = Path(run_dir) if run_dir is not None else None
    obs_shape = tuple(env.observation_space.shape)
    agent = DQNAgent(obs_shape, int(env.action_space.n), c, device=device)
    replay = make_replay(env, c, agent.device)
    random.seed(c.seed)

    step = frames = episode = 0
    wall_offset = 0.0
    best_mean, best_weights = -math.inf, None
    episodes: list[dict[str, float]] = []
    ckpt_path = run_dir / "checkpoint.pt" if run_dir else None

    if run_dir is not None:
        run_dir.mkdir(parents=True, exist_ok=True)
        meta = {
            "dqn": c.to_dict(),
            "env": env_config or {},
            "obs_shape": list(obs_shape),
            "n_actions": int(env.action_space.n),
            "seed": c.seed,
            "total_steps": total_steps,
            "versions": versions(),
        }
        if resume:
            if not ckpt_path.exists():
                raise CheckpointError(f"{ckpt_path}: nothing to resume from (no checkpoint)")
            saved = load_json(run_dir / "config.json")
            # Compare as JSON sees them: tuples (conv, hidden) come back from config.json as lists.
            now = json.loads(json.dumps({"dqn": meta["dqn"], "env": meta["env"]}))
            diff = sorted(
                k
                for k in set(saved["dqn"]) | set(now["dqn"])
                if k != "extra" and saved["dqn"].get(k) != now["dqn"].get(k)
            )
            if diff or saved.get("env", {}) != now["env"]:
                raise ValueError(
                    f"{run_dir}: config differs from the saved run in {diff or ['env']}; "
                    "resume with the same config or start a new run directory"
                )
            ck = safe_load(ckpt_path, map_location=agent.device)
            try:
                agent.load_state_dict(ck["agent"])
            except RuntimeError as e:
                load_into(agent.online, ck["agent"]["online"], ckpt_path)  # clear error
                raise CheckpointError(f"{ckpt_path}: {e}") from e
            step, frames, episode = ck["step"], ck["frames"], ck["episode"]
            wall_offset = ck["wall_time"]
            best_mean = ck["best_mean"]
            best_weights = ck.get("best_weights")
            _set_rng_states(ck["rng"])
            truncate_episodes(run_dir / "episodes.csv", episode)
            episodes = read_episodes(run_dir) if episode else []
            replay_path = run_dir / "replay.pt"
            if ck.get("replay_saved") and replay_path.exists():
                replay.load_state_dict(from_torch_tree(safe_load(replay_path)))
                log(f"resumed at step {step}, episode {episode}; replay restored ({len(replay)})")
            else:
                log(
                    f"resumed at step {step}, episode {episode}; replay was not saved: refilling "
                    f"{c.learning_starts} transitions before updates continue"
                )
            meta["total_steps"] = max(total_steps, saved.get("total_steps", 0))
        elif (run_dir / "checkpoint.pt").exists() or (run_dir / "episodes.csv").exists():
            raise FileExistsError(
                f"{run_dir} already holds a run; pass resume=True to continue it or pick a new dir"
            )
        save_json(run_dir / "config.json", meta)

    def checkpoint(with_replay: bool) -> None:
        if ckpt_path is None:
            return
        if with_replay:
            atomic_torch_save(to_torch_tree(replay.state_dict()), run_dir / "replay.pt")
        atomic_torch_save(
            {
                "agent": agent.state_dict(),
                "step": step,
                "frames": frames,
                "episode": episode,
                "wall_time": wall_offset + time.perf_counter() - t0,
                "best_mean": best_mean,
                "best_weights": best_weights,
                "rng": _rng_states(),
                "replay_saved": with_replay,
            },
            ckpt_path,
        )
        final = half_state(agent.online)
        save_model(
            run_dir / "model.pt",
            obs_shape,
            agent.n_actions,
            c,
            {"final": final, "best": best_weights or final},
        )

    t0 = time.perf_counter()
    stop_reason = "budget"
    last_ckpt = step
    ep_return, ep_len, ep_losses, ep_early = 0.0, 0, [], False
    mid_episode = False  # replay's last transition neither terminated nor truncated
    bar = tqdm(total=total_steps, initial=step, disable=not progress, unit="step", smoothing=0.05)
    obs, _ = env.reset(seed=episode_seed(c.seed, episode))
    try:
        while step < total_steps:
            epsilon = agent.epsilon(step)
            action = agent.act(obs, epsilon)
            next_obs, reward, terminated, truncated, info = env.step(action)
            replay.add(obs, action, reward, next_obs, terminated, truncated)
            mid_episode = not (terminated or truncated)
            obs = next_obs  # easy to miss: the next decision starts from s'
            step += 1
            frames += int(info.get("frames", 1))
            ep_return += float(reward)
            ep_len += 1
            ep_early = ep_early or bool(info.get("early_stop", False))
            bar.update(1)

            if len(replay) >= c.learning_starts and step % c.train_every == 0:
                for _ in range(c.gradient_steps):
                    loss = agent.update(replay.sample(c.batch_size))
                    if not math.isfinite(loss):
                        stop_reason = f"non-finite loss ({loss}) at step {step}"
                        log(f"stopping: {stop_reason}; the last checkpoint is kept as it was")
                        bar.close()
                        return TrainResult(episodes, stop_reason, step, frames, run_dir, agent)
                    ep_losses.append(loss)
            if step % c.target_update == 0:
                agent.sync_target()

            if terminated or truncated:
                row = {
                    "episode": episode,
                    "steps": step,
                    "frames": frames,
                    "return": ep_return,
                    "length": ep_len,
                    "epsilon": epsilon,
                    "wall_time": round(wall_offset + time.perf_counter() - t0, 3),
                    "mean_loss": float(np.mean(ep_losses)) if ep_losses else float("nan"),
                    "early_stop": int(ep_early),
                }
                episodes.append(row)
                episode += 1
                if run_dir is not None:
                    append_episodes(run_dir / "episodes.csv", [row])
                recent = [e["return"] for e in episodes[-window:]]
                mean = float(np.mean(recent))
                if len(recent) == window and mean > best_mean:
                    best_mean, best_weights = mean, half_state(agent.online)
                bar.set_postfix(ep=episode, mean20=f"{mean:.1f}", eps=f"{epsilon:.3f}")
                if step - last_ckpt >= checkpoint_every:
                    checkpoint(save_replay)
                    last_ckpt = step
                if stop_at is not None and len(recent) == window and mean > stop_at:
                    stop_reason = f"goal: mean of last {window} returns {mean:.1f} > {stop_at}"
                    break
                if max_episodes is not None and episode >= max_episodes:
                    stop_reason = f"max_episodes ({max_episodes})"
                    break
                ep_return, ep_len, ep_losses, ep_early = 0.0, 0, [], False
                obs, _ = env.reset(seed=episode_seed(c.seed, episode))
    except KeyboardInterrupt:
        stop_reason = "interrupted"
        log(f"interrupted at step {step}: saving a checkpoint (the unfinished episode is dropped)")
    except BaseException:
        bar.close()
        if ckpt_path is not None and last_ckpt > 0:
            log(f"error at step {step}: the checkpoint of step {last_ckpt} is kept")
        raise
    bar.close()
    # Save replay only at an episode boundary: a resumed run starts a new episode, which a
    # buffer holding half an episode (budget or Ctrl-C mid-episode) would refuse to chain onto.
    with_replay = save_replay and not mid_episode and stop_reason != "interrupted"
    if save_replay and not with_replay:
        log("replay not saved: the run stopped mid-episode or was interrupted (resume refills it)")
    checkpoint(with_replay)
    if stop_reason != "budget":
        log(f"stopped: {stop_reason}")
    return TrainResult(episodes, stop_reason, step, frames, run_dir, agent)
