"""The training loop: one loop for CarRacing, the robot env, CartPole and the notebooks.

``train`` interacts with a Gymnasium env, fills replay, updates every ``train_every`` steps once
``learning_starts`` transitions are stored, syncs the target, logs each episode, checkpoints, and
resumes. Ctrl-C saves a checkpoint and returns the log so far.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from tqdm.auto import tqdm

from .agent import DQNAgent
from .config import DQNConfig
from .replay import FrameReplayBuffer, PrioritizedReplay, Replay, ReplayBuffer
from .runs import TRAIN_SEED_STRIDE, TrainingRun, episode_seed  # noqa: F401  (re-exported)
from .worker import make_stepper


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


def make_replay(env: gym.Env, config: DQNConfig, device: torch.device) -> Replay:
    """A frame-sharing buffer behind a uint8 FrameStackObservation, else a plain ring; either
    wrapped in a PrioritizedReplay when ``config.per_alpha > 0``."""
    buffer = _uniform_replay(env, config, device)
    if config.per_alpha > 0:
        return PrioritizedReplay(buffer, config.per_alpha, config.per_beta, config.per_beta_steps)
    return buffer


def _uniform_replay(env: gym.Env, config: DQNConfig, device: torch.device):
    space = env.observation_space
    seed = config.seed + 1
    steps = {"n_step": config.n_step, "gamma": config.gamma}
    if find_frame_stack(env) is not None and space.dtype == np.uint8:
        # RGB stacks (stack, H, W, 3) are stored channel-first: ConvQNet folds the batches
        # without a copy, the same values (bench/rgb_layout.py times the update both ways)
        rgb = len(space.shape) == 4
        return FrameReplayBuffer(config.buffer_size, tuple(space.shape[1:]), space.shape[0],
                                 device=device, seed=seed, channels_first=rgb,
                                 **steps)  # fmt: skip
    return ReplayBuffer(
        config.buffer_size, tuple(space.shape), space.dtype, device=device, seed=seed, **steps
    )


def train(
    env: gym.Env,
    config: DQNConfig,
    total_steps: int,
    run_dir: str | Path | None = None,
    *,
    resume: bool = False,
    overwrite: bool = False,
    env_config: dict[str, Any] | None = None,
    stop_at: float | None = None,
    window: int = 20,
    max_episodes: int | None = None,
    checkpoint_every: int = 10_000,
    save_replay: bool = False,
    progress: bool = True,
    device: torch.device | str | None = None,
    overlap: bool = False,
    validation=None,
    log=print,
    allow_inexact_resume: bool = False,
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
            While training, ``run_dir`` is locked (``fcntl.flock``): a second trainer is refused.
        overwrite: start afresh in a ``run_dir`` that already holds files (the run's own files
            are removed first); without it or ``resume``, a non-empty ``run_dir`` is refused.
        env_config: the env settings, saved in config.json (so ``eval`` can rebuild the env).
        stop_at: stop early once the mean return of the last ``window`` episodes exceeds this.
        window: episodes in the rolling mean (the brief's 20).
        max_episodes: stop after this many episodes in total.
        checkpoint_every: agent steps between checkpoints (taken at the next episode end).
        save_replay: also save the replay buffer with each checkpoint (can be GBs).
        progress: show a tqdm bar with the rolling mean.
        device: torch device; default CUDA when present.
        overlap: step the env in a worker process while the update runs (``step_async`` ->
            update -> ``step_wait``); the results are the same either way. Off by default: on
            this project's 2-vCPU machine it measured no faster (bench/README.md), the
            update slowing beside the env; it pays where the env and the learner get a
            physical core each.
        validation: a :class:`dqnlib.evaluate.Validation`: greedy episodes on fixed validation
            seeds every ``validation.every`` steps (at the next episode end, and at the end),
            logged to validation.csv; model.pt's 'best' is then the best validated policy.
        log: where messages go (e.g. ``print`` or ``logging.info``).
        allow_inexact_resume: on resume, a replay file the checkpoint names but that is lost
            refills the replay (not an exact resume) instead of being an error.
    """
    if not isinstance(env.action_space, gym.spaces.Discrete):
        raise TypeError(f"DQN needs a Discrete action space, got {env.action_space}")
    if not (isinstance(total_steps, int) and total_steps >= 1):
        raise ValueError(f"total_steps={total_steps!r} must be an integer >= 1")
    c = config
    obs_shape = tuple(env.observation_space.shape)
    agent = DQNAgent(obs_shape, int(env.action_space.n), c, device=device)
    replay = make_replay(env, c, agent.device)
    random.seed(c.seed)
    run = TrainingRun(
        agent, replay, c, total_steps, run_dir, resume=resume, overwrite=overwrite,
        env_config=env_config,
        obs_shape=obs_shape, n_actions=int(env.action_space.n), window=window, stop_at=stop_at,
        max_episodes=max_episodes, checkpoint_every=checkpoint_every, save_replay=save_replay,
        log=log, validation=validation, allow_inexact_resume=allow_inexact_resume,
    )  # fmt: skip
    bar = tqdm(total=total_steps, initial=run.step, disable=not progress, unit="step",
               smoothing=0.05)  # fmt: skip
    env = make_stepper(env, overlap)
    try:
        obs = run.start(env)
        while run.step < total_steps:
            epsilon = agent.epsilon(run.step)
            action = agent.act(obs, epsilon)
            env.step_async(action)  # with overlap, the env steps in its worker process...
            if run.should_update(len(replay)):
                agent.set_step(run.step)  # the lr schedule, if any
                replay.set_step(run.step)  # prioritized: its importance-sampling beta
                for _ in range(c.gradient_steps):  # ...while we learn (else it steps next)
                    batch = replay.sample(c.batch_size)
                    if not run.log_loss(agent.update(batch)):
                        return TrainResult(run.episodes, run.stop_reason, run.step, run.frames,
                                           run.run_dir, agent)  # fmt: skip
                    replay.after_update(batch, agent.td_errors)  # prioritized: new priorities
            next_obs, reward, terminated, truncated, info = env.step_wait()
            replay.add(obs, action, reward, next_obs, terminated, truncated)
            obs = next_obs  # easy to miss: the next decision starts from s'
            run.record_step(reward, terminated, truncated, info)
            bar.update(1)
            if run.step % c.target_update == 0:
                agent.sync_target()
            if terminated or truncated:
                if run.end_episode(epsilon) is None:
                    break
                bar.set_postfix(ep=run.episode, mean20=f"{run.mean:.1f}", eps=f"{epsilon:.3f}")
                obs = run.start(env)
    except KeyboardInterrupt:
        run.interrupted()
    except BaseException:
        run.failed()
        raise
    finally:
        bar.close()
        env.close()
    run.finish()
    return TrainResult(run.episodes, run.stop_reason, run.step, run.frames, run.run_dir, agent)
