"""The training loop: one loop for CarRacing, the robot env, CartPole and the notebooks.

``train`` interacts with a Gymnasium env, fills replay, updates every ``train_every`` steps once
``learning_starts`` transitions are stored, syncs the target, logs each episode, checkpoints, and
resumes. Ctrl-C saves a checkpoint and returns the log so far.
"""

from __future__ import annotations

import random
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from tqdm.auto import tqdm

from .agent import DQNAgent
from .config import DQNConfig
from .replay import FrameReplayBuffer, PerEnvReplay, PrioritizedReplay, Replay, ReplayBuffer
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


def make_replay(env: gym.Env, config: DQNConfig, device: torch.device, n_envs: int = 1) -> Replay:
    """A frame-sharing buffer behind a uint8 FrameStackObservation, else a plain ring; either
    wrapped in a PrioritizedReplay when ``config.per_alpha > 0``. With ``n_envs > 1``, a
    :class:`PerEnvReplay` of one such buffer per env, each ``buffer_size / n_envs`` long."""
    if n_envs > 1:
        if config.per_alpha > 0:
            raise ValueError("prioritized replay (per_alpha > 0) takes one env: n_envs=1")
        size = -(-config.buffer_size // n_envs)
        subs = [_uniform_replay(env, config, "cpu", size) for _ in range(n_envs)]
        return PerEnvReplay(subs, device, seed=config.seed + 1)
    buffer = _uniform_replay(env, config, device)
    if config.per_alpha > 0:
        return PrioritizedReplay(buffer, config.per_alpha, config.per_beta, config.per_beta_steps)
    return buffer


def _uniform_replay(env: gym.Env, config: DQNConfig, device, capacity: int | None = None):
    space = env.observation_space
    seed = config.seed + 1
    capacity = config.buffer_size if capacity is None else capacity
    steps = {"n_step": config.n_step, "gamma": config.gamma}
    if find_frame_stack(env) is not None and space.dtype == np.uint8:
        # RGB stacks (stack, H, W, 3) are stored channel-first: ConvQNet folds the batches
        # without a copy, the same values (bench/rgb_layout.py times the update both ways)
        rgb = len(space.shape) == 4
        return FrameReplayBuffer(capacity, tuple(space.shape[1:]), space.shape[0],
                                 device=device, seed=seed, channels_first=rgb,
                                 **steps)  # fmt: skip
    return ReplayBuffer(
        capacity, tuple(space.shape), space.dtype, device=device, seed=seed, **steps
    )


def train(
    env: gym.Env | Sequence[gym.Env],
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
    overlap: bool | None = None,
    validation=None,
    log=print,
    allow_inexact_resume: bool = False,
) -> TrainResult:
    """Train a DQN-family agent on ``env`` for ``total_steps`` agent steps.

    Args:
        env: a Gymnasium env with a Discrete action space, or a list of ``n_envs`` such envs
            (alike, each built on its own) to step side by side: one batched forward pass
            picks the greedy actions of all, each env's transitions go to its own replay
            buffer (:class:`PerEnvReplay`), env k's episodes have their own seeds
            (:class:`~dqnlib.runs.actors.EnvSlots`), and updates come per env step as with
            one env (``train_every`` agent steps of all envs together apart). The results
            depend on ``n_envs`` (config.json records it, a resume must use the same), and
            episodes.csv gets an ``env`` column.
        config: hyperparameters (the method is ``config.double`` / ``config.dueling``).
        total_steps: budget in agent steps (decisions, of all envs together; with action repeat
            K, ~K env frames each).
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
        checkpoint_every: agent steps between checkpoints (taken at the next episode end; with
            several envs, once each has ended one, the envs that end first waiting for the rest).
        save_replay: also save the replay buffer with each checkpoint (can be GBs).
        progress: show a tqdm bar with the rolling mean.
        device: torch device; default CUDA when present.
        overlap: step the env(s) in worker processes while the update runs (``step_async`` ->
            update -> ``step_wait``); the results are the same either way. Default: on for
            several envs (each its own process: what they are for), off for one (on this
            project's 2-vCPU machine one worker measured no faster, bench/README.md; it pays
            where the env and the learner get a physical core each).
        validation: a :class:`dqnlib.evaluate.Validation`: greedy episodes on fixed validation
            seeds every ``validation.every`` steps (at the next episode end, and at the end),
            logged to validation.csv; model.pt's 'best' is then the best validated policy.
        log: where messages go (e.g. ``print`` or ``logging.info``).
        allow_inexact_resume: on resume, a replay file the checkpoint names but that is lost
            refills the replay (not an exact resume) instead of being an error.
    """
    envs = list(env) if isinstance(env, list | tuple) else [env]
    first = envs[0] if envs else None
    if first is None or not isinstance(first.action_space, gym.spaces.Discrete):
        raise TypeError(
            f"DQN needs a Discrete action space, got {getattr(first, 'action_space', None)}"
        )
    if any(e.observation_space != first.observation_space or e.action_space != first.action_space
           for e in envs):  # fmt: skip
        raise ValueError("the envs of one training must share their observation and action spaces")
    if len({id(e) for e in envs}) != len(envs):
        raise ValueError("the envs of one training must be distinct objects, each built anew")
    if not (isinstance(total_steps, int) and total_steps >= 1):
        raise ValueError(f"total_steps={total_steps!r} must be an integer >= 1")
    # The workers fork first, before the replay is allocated or loaded: a child forked later
    # would keep the parent's replay pages alive (copy-on-write), doubling its memory.
    multi = len(envs) > 1
    steppers = [make_stepper(e, multi if overlap is None else overlap) for e in envs]
    try:
        return _train(steppers, first, config, total_steps, run_dir, device=device, resume=resume,
                      progress=progress,
                      run_kw=dict(overwrite=overwrite, env_config=env_config, stop_at=stop_at,
                                  window=window, max_episodes=max_episodes,
                                  checkpoint_every=checkpoint_every, save_replay=save_replay,
                                  log=log, validation=validation,
                                  allow_inexact_resume=allow_inexact_resume))  # fmt: skip
    finally:
        for s in steppers:
            s.close()


def _train(envs, first: gym.Env, c: DQNConfig, total_steps: int, run_dir, *, device, resume,
           progress, run_kw) -> TrainResult:  # fmt: skip
    """``train`` once its envs are steppers: build the agent, the replay and the run, loop."""
    obs_shape = tuple(first.observation_space.shape)
    n_actions = int(first.action_space.n)
    agent = DQNAgent(obs_shape, n_actions, c, device=device)
    replay = make_replay(first, c, agent.device, n_envs=len(envs))
    random.seed(c.seed)
    run = TrainingRun(agent, replay, c, total_steps, run_dir, resume=resume,
                      obs_shape=obs_shape, n_actions=n_actions, n_envs=len(envs),
                      **run_kw)  # fmt: skip
    bar = tqdm(total=total_steps, initial=run.step, disable=not progress, unit="step",
               smoothing=0.05)  # fmt: skip
    try:
        if not _loop(envs, agent, replay, run, bar, total_steps):
            return TrainResult(run.episodes, run.stop_reason, run.step, run.frames,
                               run.run_dir, agent)  # fmt: skip
    except KeyboardInterrupt:
        run.interrupted()
    except BaseException:
        run.failed()
        raise
    finally:
        bar.close()
    run.finish()
    return TrainResult(run.episodes, run.stop_reason, run.step, run.frames, run.run_dir, agent)


def _loop(envs, agent: DQNAgent, replay, run: TrainingRun, bar, total_steps: int) -> bool:
    """The algorithm: act, step, learn, store, sync, log, for ``total_steps`` agent steps of
    all envs. False where an update's loss was not finite (the run ends there)."""
    c = agent.config
    sinks = getattr(replay, "envs", [replay])  # env k's transitions go to sinks[k]
    obs = [run.start(e, k) for k, e in enumerate(envs)]
    while run.step < total_steps:
        epsilon = agent.epsilon(run.step)
        todo = run.slots.stepping(total_steps - run.step)  # not waiting for a checkpoint
        if len(envs) == 1:
            actions = [agent.act(obs[0], epsilon)]
        else:  # one forward pass for all the envs' greedy actions
            actions = agent.act_batch([obs[k] for k in todo], epsilon)
        for k, action in zip(todo, actions, strict=True):
            envs[k].step_async(action)  # with overlap, the envs step in their workers...
        due = run.updates_due(len(todo), len(replay))  # train_every env steps apart
        if due:
            agent.set_step(run.step)  # the lr schedule, if any
            replay.set_step(run.step)  # prioritized: its importance-sampling beta
        for _ in range(due * c.gradient_steps):  # ...while we learn (else they step next)
            batch = replay.sample(c.batch_size)
            if not run.log_loss(agent.update(batch)):
                return False
            replay.after_update(batch, agent.td_errors)  # prioritized: new priorities
        ended = []
        for k, action in zip(todo, actions, strict=True):
            next_obs, reward, terminated, truncated, info = envs[k].step_wait()
            sinks[k].add(obs[k], action, reward, next_obs, terminated, truncated)
            obs[k] = next_obs  # easy to miss: the next decision starts from s'
            run.record_step(reward, terminated, truncated, info, k)
            bar.update(1)
            if run.step % c.target_update == 0:
                agent.sync_target()
            if terminated or truncated:
                ended.append(k)
        for k in ended:  # logged in env order; with a checkpoint due, envs wait for it
            if run.end_episode(epsilon, k) is None:
                return True
            bar.set_postfix(ep=run.episode, mean20=f"{run.mean:.1f}", eps=f"{epsilon:.3f}")
        for k in run.starts():
            obs[k] = run.start(envs[k], k)
    return True
