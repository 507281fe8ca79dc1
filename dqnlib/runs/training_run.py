"""The bookkeeping of one training run (:class:`TrainingRun`): counters, the episode log, best
weights, validation, checkpoints and resume, so that ``train()`` reads as the algorithm."""

from __future__ import annotations

import os
import random
import secrets
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .. import kernels
from ..config import DQNConfig
from .actors import EnvSlots, episode_seed, rng_states, set_rng_states, versions
from .files import (
    EPISODE_FIELDS,
    CheckpointError,
    append_episodes,
    append_rows,
    atomic_torch_save,
    load_into,
    load_json,
    read_episodes,
    save_json,
    write_rows,
)
from .policy import half_state, save_model
from .replay_state import remove_replays, save_replay_state
from .resume import (
    Logs,
    best_rolling_mean,
    best_validation,
    read_checkpoint,
    read_committed,
    read_logs,
    saved_config,
)
from .rundir import (
    lock_run_dir,
    pause_for_tests,
    refuse_links,
    remove_run_files,
    remove_stale_temp_files,
    run_dir_contents,
    unlock_run_dir,
)


class TrainingRun:
    """The bookkeeping of one training run, so that ``train()`` reads as the algorithm.

    It owns the counters (agent steps, env frames, episodes), the episode being played, the
    rolling mean and the best weights, and the run directory: config.json, the episode log,
    checkpoints (taken at episode ends every ``checkpoint_every`` steps) and resume.

    Args:
        agent, replay: the learner and its buffer (restored on resume).
        config: the hyperparameters (``config.seed`` seeds the episodes).
        total_steps: the budget in agent steps.
        run_dir: where the files go, or None for nothing on disk.
        resume: continue the run in ``run_dir`` from its checkpoint; without checkpoint.pt (a
            fresh clone of a stopped run's committed files), from model.pt's 'final' weights and
            the logs (``_resume_from_model``: not exact; a run killed mid-way goes back to
            the step model.pt's 'final' weights record); a dir whose run was killed before its
            first checkpoint starts over from step 0.
        overwrite: start afresh in a ``run_dir`` that holds files (the run's own are removed);
            without it (or ``resume``) a non-empty dir is refused.
        allow_inexact_resume: a replay file the checkpoint names but that is lost (deleted)
            refills instead of being an error (a run that reached its budget refills anyway:
            the campaign removes a finished run's replay).
        env_config, obs_shape, n_actions: saved in config.json.
        window, stop_at, max_episodes, checkpoint_every, save_replay: see ``train``.
        log: where messages go.
        validation: a :class:`dqnlib.evaluate.Validation`, or None: it picks the policy 'best'
            when given, and its ``score(mean, success)`` ranks validated policies on resume.
    """

    def __init__(
        self,
        agent,
        replay,
        config: DQNConfig,
        total_steps: int,
        run_dir: str | os.PathLike | None,
        *,
        resume: bool,
        env_config: dict[str, Any] | None,
        obs_shape: tuple[int, ...],
        n_actions: int,
        window: int,
        stop_at: float | None,
        max_episodes: int | None,
        checkpoint_every: int,
        save_replay: bool,
        log,
        overwrite: bool = False,
        validation=None,
        allow_inexact_resume: bool = False,
        n_envs: int = 1,
    ):
        self.agent, self.replay, self.config = agent, replay, config
        self.allow_inexact_resume = allow_inexact_resume
        self.total_steps = total_steps
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.window, self.stop_at, self.max_episodes = window, stop_at, max_episodes
        self.checkpoint_every, self.save_replay, self.log = checkpoint_every, save_replay, log
        self.obs_shape, self.n_actions = tuple(obs_shape), int(n_actions)
        self.step = self.frames = self.episode = 0
        self.wall_offset = 0.0
        self.best_mean, self.best_weights = -np.inf, None
        self.validation = validation
        self.best_val, self.best_val_weights, self.last_val = -np.inf, None, 0
        self.episodes: list[dict[str, float]] = []
        self.stop_reason = "budget"
        self.ckpt_replay: str | None = None  # the replay file the current checkpoint.pt names
        self._resume_from: str | None = None  # "model.pt": resumed without checkpoint.pt
        self.ckpt_frames = 0
        self.slots = EnvSlots(n_envs)  # the episode each env plays, its seed stream
        self.episode_fields = EPISODE_FIELDS + (("env",) if n_envs > 1 else ())
        self._lock: int | None = None
        self._short_replay_logged = False
        if self.run_dir is not None:
            if resume and overwrite:
                raise ValueError("resume and overwrite exclude each other")
            try:
                self._open(resume, overwrite, env_config)
            except BaseException:
                self.close()
                raise
        self.last_ckpt = self.step
        self._t0 = time.perf_counter()

    # ------------------------------------------------------------------ the run directory
    @property
    def ckpt_path(self) -> Path | None:
        return self.run_dir / "checkpoint.pt" if self.run_dir is not None else None

    def _open(self, resume: bool, overwrite: bool, env_config: dict[str, Any] | None) -> None:
        c, run_dir = self.config, self.run_dir
        self._lock = lock_run_dir(run_dir)  # for the whole run; a second process gets the pid
        stale = remove_stale_temp_files(run_dir)
        if stale:
            self.log(f"removed {len(stale)} temp file(s) a killed run left: {', '.join(stale)}")
        meta = {
            "dqn": c.to_dict(),
            "env": env_config or {},
            "obs_shape": list(self.obs_shape),
            "n_actions": self.n_actions,
            "seed": c.seed,
            "total_steps": self.total_steps,
            "versions": versions(),
            "runtime": kernels.runtime(),  # this (re)start's; not compared on resume
        }
        if self.slots.n > 1:  # absent: one env, as every run before n_envs was
            meta["n_envs"] = self.slots.n
        keep_replay = None
        if resume:
            refuse_links(run_dir)  # a resume uses the run's files: none may lead outside it
            saved, keep_replay = self._resume(meta)
            if self.step > self.total_steps:  # it would end at once, as if at its budget
                budget = saved.get("total_steps")
                raise ValueError(
                    f"{run_dir}: total_steps={self.total_steps:,} (--steps) is below the "
                    f"{self.step:,} steps the run has done; the budget is a total: resume with "
                    f"at least {self.step:,} (its saved budget: "
                    f"{f'{budget:,}' if isinstance(budget, int) else 'none'})"
                )
            meta["total_steps"] = max(self.total_steps, saved.get("total_steps", 0))
            # Every resume on record: an exact one (replay restored) or not (replay refilled
            # with the current policy, or a restart from step 0 when no checkpoint existed).
            # "from": "model.pt" where checkpoint.pt was gone (its weights, a new optimizer).
            record = {"step": self.step, "replay": self._resume_kind}
            if self._resume_from:  # and its frames: a kill before the next checkpoint
                record |= {"from": self._resume_from, "frames": self.frames}  # goes back here
            meta["resumes"] = [*saved.get("resumes", []), record]
            counted = self._resume_kind != "restart" and not self._resume_from  # checkpoint's
            logs = read_logs(run_dir, self.episode, self.step, self.ckpt_path if counted else None)
        else:
            held = run_dir_contents(run_dir)
            if held and not overwrite:
                more = ", ..." if len(held) > 4 else ""
                raise FileExistsError(
                    f"{run_dir} is not empty ({', '.join(held[:4])}{more}): pass resume=True "
                    "(--resume) to continue the run in it, overwrite=True (--overwrite) to "
                    "replace it, or pick a new dir"
                )
            if held:
                gone = remove_run_files(run_dir)
                self.log(f"overwrite: removed {', '.join(gone) or 'nothing'} from {run_dir}")
        # Only now, with everything loaded, does anything on disk change.
        if resume:
            self._keep_logs(logs)
        remove_replays(run_dir, keep=keep_replay)
        self.ckpt_replay = keep_replay  # the replay file checkpoint.pt names (None: none)
        self.ckpt_frames = self.frames
        save_json(run_dir / "config.json", meta)

    def _keep_logs(self, logs: Logs) -> None:
        """Rewrite the logs with only the rows the resume keeps (it logs the rest again)."""
        run_dir = self.run_dir
        if logs.episodes is not None:
            write_rows(run_dir / "episodes.csv", self.episode_fields, logs.episodes[1])
        self.episodes = read_episodes(run_dir) if self.episode else []
        if logs.validation is not None:
            write_rows(run_dir / "validation.csv", *logs.validation)

    def _resume(self, meta: dict[str, Any]) -> tuple[dict[str, Any], str | None]:
        """Load the checkpoint (and its replay) into memory; nothing on disk changes here.
        Returns the saved config.json and the name of the replay file restored (or None)."""
        run_dir, ckpt_path, agent = self.run_dir, self.ckpt_path, self.agent
        saved = saved_config(run_dir, meta)
        if saved.get("n_envs", 1) != self.slots.n:
            raise ValueError(
                f"{run_dir}: the run steps n_envs={saved.get('n_envs', 1)} envs, not "
                f"{self.slots.n}: resume it with as many (--n-envs, a spec's n_envs)"
            )
        if not ckpt_path.exists():
            if self._resume_from_model(saved):  # a stopped run's committed files, no checkpoint
                self._resume_kind, self._resume_from = "refilled", "model.pt"
                return saved, None
            self.log(  # killed before its first checkpoint: nothing to restore
                f"{ckpt_path}: no checkpoint yet (the run stopped before its first one): "
                "starting over from step 0"
            )
            self._resume_kind = "restart"
            return saved, None
        # A run that reached its budget may have lost its replay by design (the campaign removes
        # it once the run is done); a run stopped before it needs it to resume exactly.
        lost_ok = self.allow_inexact_resume or bool(saved.get("completed"))
        found = read_checkpoint(run_dir, agent.device, lost_replay_ok=lost_ok)
        ck = found.state
        try:
            agent.load_state_dict(ck["agent"])
        except RuntimeError as e:
            load_into(agent.online, ck["agent"]["online"], ckpt_path)  # clear error
            raise CheckpointError(f"{ckpt_path}: {e}") from e
        except (KeyError, TypeError, ValueError) as e:
            raise CheckpointError(f"{ckpt_path}: incomplete agent state ({e!r})") from e
        if found.replay_state is not None:
            try:
                self.replay.load_state_dict(found.replay_state)
            except (KeyError, TypeError, ValueError) as e:
                raise CheckpointError(
                    f"{run_dir / found.replay_file}: does not fit this replay buffer ({e})"
                ) from e
        try:
            set_rng_states(ck["rng"])
        except (KeyError, TypeError, ValueError, RuntimeError) as e:
            raise CheckpointError(f"{ckpt_path}: unusable RNG states ({e!r})") from e
        self.step, self.frames, self.episode = ck["step"], ck["frames"], ck["episode"]
        self.slots.played = list(ck.get("env_episodes", [self.episode]))
        self.wall_offset = ck["wall_time"]
        self.best_mean = ck["best_mean"]
        self.best_weights = ck.get("best_weights")
        self.best_val = ck.get("best_val", -np.inf)
        self.best_val_weights = ck.get("best_val_weights")
        self.last_val = ck.get("last_val", 0)
        where = f"resumed at step {self.step}, episode {self.episode}"
        if found.replay_state is not None:
            self.log(f"{where}; replay restored ({len(self.replay)})")
            self._resume_kind = "restored"
            return saved, found.replay_file
        self._resume_kind = "refilled"
        why = "was not saved" if found.replay_file is None else f"{found.replay_file} is gone"
        self.log(
            f"{where}; replay {why}: refilling "
            f"{self.config.learning_starts} transitions before updates continue"
        )
        return saved, None

    def _resume_from_model(self, saved: dict[str, Any]) -> bool:
        """Continue a stopped run whose checkpoint.pt is gone (a fresh clone of its committed
        files) from what it committed (see :func:`~dqnlib.runs.resume.read_committed`):
        model.pt's 'final' float16 weights (online, and the target a copy of them), 'best' /
        'best_train', and the counters and best scores read back from episodes.csv and
        validation.csv (rows past the step are dropped). Not exact: the optimizer's moments
        start again, the RNGs are seeded from (seed, step), and the replay refills. False
        (nothing changed) where the files do not allow it."""
        agent, c = self.agent, self.config
        found = read_committed(self.run_dir, saved, self.log)
        if found is None:
            return False
        steps, weights, rows = found.step, found.weights, found.episodes
        load_into(agent.online, weights["final"], found.model_path)
        agent.target.load_state_dict(agent.online.state_dict())
        agent.updates = 0
        agent.rng = np.random.default_rng([c.seed, steps])
        seed = c.seed * 1_000_003 + steps
        random.seed(seed)
        torch.manual_seed(seed)
        self.step, self.frames, self.episode = steps, found.frames, len(rows)
        self.episodes = rows
        n = self.slots.n
        self.slots.played = [sum(int(r.get("env", 0)) == k for r in rows) for k in range(n)]
        self.wall_offset = rows[-1]["wall_time"] if rows else 0.0
        best_mean = best_rolling_mean([r["return"] for r in rows], self.window)
        if best_mean is not None and ("best_train" in weights or self.validation is None):
            self.best_mean = best_mean
            self.best_weights = weights.get("best_train", weights.get("best"))
        if self.validation is not None:
            val = self.run_dir / "validation.csv"
            best = best_validation(val, steps, self.validation.score)
            if best is not None:
                (self.best_val, self.last_val), self.best_val_weights = best, weights.get("best")
        self.log(
            f"{self.ckpt_path.name} is missing: continuing at step {steps}, episode "
            f"{self.episode} from {found.model_path.name}'s final float16 weights (target "
            f"copied, optimizer new, replay refilled with {c.learning_starts} transitions "
            "first): not an exact resume"
        )
        return True

    def close(self) -> None:
        """Release the run dir's lock (idempotent)."""
        unlock_run_dir(self._lock)
        self._lock = None

    def wall_time(self) -> float:
        return self.wall_offset + time.perf_counter() - self._t0

    def checkpoint(self, with_replay: bool) -> None:
        """checkpoint.pt (everything to resume), the replay if asked, and model.pt.

        The replay goes to a new file that checkpoint.pt then names, and older replay files are
        removed only after checkpoint.pt is replaced: a kill anywhere leaves a checkpoint and
        the replay that belongs to it (never a newer replay with an older checkpoint)."""
        if self.ckpt_path is None:
            return
        agent = self.agent
        replay_file = None
        if with_replay:
            replay_file = f"replay-{self.step}-{secrets.token_hex(4)}.pt"
            save_replay_state(self.replay.state_dict(copy=False), self.run_dir, replay_file)
            pause_for_tests("replay-saved")
        atomic_torch_save(
            {
                "agent": agent.state_dict(),
                "step": self.step,
                "frames": self.frames,
                "episode": self.episode,
                "wall_time": self.wall_time(),
                "best_mean": self.best_mean,
                "best_weights": self.best_weights,
                "best_val": self.best_val,
                "best_val_weights": self.best_val_weights,
                "last_val": self.last_val,
                "rng": rng_states(),
                "replay_saved": with_replay,
                "replay_file": replay_file,
            }
            | ({"env_episodes": list(self.slots.played)} if self.slots.n > 1 else {}),
            self.ckpt_path,
        )
        remove_replays(self.run_dir, keep=replay_file)
        self.ckpt_replay, self.ckpt_frames = replay_file, self.frames
        final = half_state(agent.online)
        save_model(
            self.run_dir / "model.pt",
            self.obs_shape,
            agent.n_actions,
            self.config,
            self.policies(final),
            final_at={"step": self.step, "frames": self.frames},
        )

    def policies(self, final: dict) -> dict[str, dict]:
        """model.pt's policies: 'final'; 'best', chosen by validation where it ran (else by the
        rolling training mean); 'best_train', by the rolling training mean."""
        best_train = self.best_weights or final
        if self.validation is None:
            return {"final": final, "best": best_train}
        return {"final": final, "best": self.best_val_weights or final, "best_train": best_train}

    def validate(self) -> dict[str, Any]:
        """Run the validation episodes now, log them to validation.csv, keep the best."""
        res = self.validation(self.agent.q_values)
        self.last_val = self.step
        row = {"steps": self.step, "frames": self.frames, "wall_time": round(self.wall_time(), 3)}
        row |= {k: res[k] for k in self.validation.FIELDS if k in res}
        if self.run_dir is not None:
            append_rows(self.run_dir / "validation.csv", [row], self.validation.FIELDS)
        score = res.get("score", res["mean"])
        if score > self.best_val:
            self.best_val, self.best_val_weights = score, half_state(self.agent.online)
        what = f"mean {res['mean']:.1f}"
        if getattr(self.validation, "select", "return") == "success":
            what = f"success {res['success']:.1%}, {what}"
        self.log(f"validation at step {self.step}: {what} (best score {self.best_val:.1f})")
        return row

    # ------------------------------------------------------------------ the loop's calls
    @property
    def mid_episode(self) -> bool:
        """An env's replay ends mid-episode (its last transition neither terminated nor
        truncated): a replay saved now could not take the resumed run's new episodes."""
        return self.slots.under_way()

    def start(self, env, k: int = 0) -> Any:
        """Reset env ``k`` for its next episode (the seed follows from its episode count)."""
        obs, _ = env.reset(seed=episode_seed(self.config.seed, self.slots.seed_index(k)))
        return obs

    def should_update(self, replay_len: int) -> bool:
        """Update at this step? (``train_every`` steps apart, once ``learning_starts`` are in.)

        Called before the step's transition is stored (the env is still stepping it), with the
        step counter not yet advanced: the update of step t sees the t - 1 transitions before it.
        """
        return self.updates_due(1, replay_len) > 0

    def updates_due(self, n_steps: int, replay_len: int) -> int:
        """The updates that the next ``n_steps`` agent steps (one per env stepped) are due:
        one per multiple of ``train_every`` they reach, so the updates per env step are those
        of one env whatever the number of envs; none before warm-up ends (see
        :meth:`should_update`, the one-env case)."""
        c = self.config
        due = (self.step + n_steps) // c.train_every - self.step // c.train_every
        if due == 0:
            return 0
        if replay_len >= c.learning_starts:
            return due
        # A frame buffer whose frame ring wraps first (very short episodes) evicts transitions
        # before it holds learning_starts sampleable ones, and may never get there: once it
        # evicts it is as full as it gets, so warm-up is over.
        evicting = getattr(self.replay, "num_added", replay_len) > replay_len
        if not (evicting and replay_len >= c.batch_size):
            return 0
        if not self._short_replay_logged:
            self._short_replay_logged = True
            self.log(
                f"replay holds at most ~{replay_len} sampleable transitions (short episodes), "
                f"fewer than learning_starts={c.learning_starts}: updates start now"
            )
        return due

    def log_loss(self, loss: float) -> bool:
        """Record an update's loss (in the episodes under way); False (and ``stop_reason``
        set) if it is not finite."""
        if not np.isfinite(loss):
            self.stop_reason = f"non-finite loss ({loss}) at step {self.step + 1}"
            self.log(f"stopping: {self.stop_reason}; the last checkpoint is kept as it was")
            self.close()  # the run ends here, writing nothing more
            return False
        for k, ep in enumerate(self.slots.playing):
            if k not in self.slots.waiting:
                ep.losses.append(loss)
        return True

    def record_step(self, reward: float, terminated: bool, truncated: bool, info: dict,
                    k: int = 0) -> None:  # fmt: skip
        """Count one agent step of env ``k``'s episode."""
        ep = self.slots.playing[k]
        ep.under_way = not (terminated or truncated)
        self.step += 1
        self.frames += int(info.get("frames", 1))
        ep.ret += float(reward)
        ep.length += 1
        stop = 2 if info.get("tile_skip") else int(bool(info.get("early_stop", False)))
        ep.early = ep.early or stop

    def end_episode(self, epsilon: float, k: int = 0) -> dict[str, Any] | None:
        """Log env ``k``'s finished episode, update the rolling mean and best weights,
        checkpoint when due (with several envs: once all have ended an episode, see
        :class:`~dqnlib.runs.actors.EnvSlots`). Returns the logged row, or None when a stop
        condition (goal, max episodes) fired. :meth:`starts` then says which envs to reset."""
        slots, ep = self.slots, self.slots.playing[k]
        row = {
            "episode": self.episode,
            "steps": self.step,
            "frames": self.frames,
            "return": ep.ret,
            "length": ep.length,
            "epsilon": epsilon,
            "wall_time": round(self.wall_time(), 3),
            "mean_loss": float(np.mean(ep.losses)) if ep.losses else float("nan"),
            "early_stop": int(ep.early),
        } | ({"env": k} if slots.n > 1 else {})
        self.episodes.append(row)
        self.episode += 1
        slots.played[k] += 1
        if self.run_dir is not None:
            append_episodes(self.run_dir / "episodes.csv", [row], self.episode_fields)
        recent = [e["return"] for e in self.episodes[-self.window :]]
        self.mean = float(np.mean(recent))
        full = len(recent) == self.window
        if full and self.mean > self.best_mean:
            self.best_mean, self.best_weights = self.mean, half_state(self.agent.online)
        if self.validation is not None and self.step - self.last_val >= self.validation.every:
            self.validate()
        slots.playing[k] = type(ep)()
        if self.step - self.last_ckpt < self.checkpoint_every:
            slots.to_start.append(k)
        else:  # due: env k waits for the others; the last to end takes the checkpoint
            slots.waiting.append(k)
            if len(slots.waiting) == slots.n:
                self.checkpoint(self.save_replay)
                self.last_ckpt = self.step
                slots.to_start += slots.waiting
                slots.waiting = []
        if self.stop_at is not None and full and self.mean > self.stop_at:
            self.stop_reason = f"goal: mean of last {self.window} returns {self.mean:.1f} > "
            self.stop_reason += f"{self.stop_at}"
            return None
        if self.max_episodes is not None and self.episode >= self.max_episodes:
            self.stop_reason = f"max_episodes ({self.max_episodes})"
            return None
        return row

    def starts(self) -> list[int]:
        """The envs to reset before the next step (each once)."""
        return self.slots.starts()

    def _mark_completion(self, step: int | None = None, frames: int | None = None) -> None:
        """config.json says whether the run reached its budget, and if not, why (``step`` and
        ``frames``: what the kept checkpoint holds, by default the current counters)."""
        if self.run_dir is None:
            return
        step = self.step if step is None else step
        path = self.run_dir / "config.json"
        meta = load_json(path)
        done = step >= meta.get("total_steps", self.total_steps)
        meta["completed"] = bool(done)
        meta["stop_reason"] = self.stop_reason
        meta["steps_done"] = step
        meta["frames_done"] = self.frames if frames is None else frames
        save_json(path, meta)

    def interrupted(self) -> None:
        self.stop_reason = "interrupted"
        if not (self.save_replay and self.ckpt_replay is not None):
            self.log(
                f"interrupted at step {self.step}: saving a checkpoint (the unfinished episode "
                "is dropped)"
            )

    def failed(self) -> None:
        if self.ckpt_path is not None and self.last_ckpt > 0:
            self.log(f"error at step {self.step}: the checkpoint of step {self.last_ckpt} is kept")
        self.close()

    def finish(self) -> None:
        """The closing checkpoint. Replay is saved only at an episode boundary: a resumed run
        starts a new episode, which a buffer holding half an episode (budget or Ctrl-C
        mid-episode) would refuse to chain onto."""
        interrupted = self.stop_reason == "interrupted"
        if interrupted and self.save_replay and self.ckpt_replay is not None:
            # Keep the last checkpoint and the replay it names rather than a closing checkpoint
            # without replay: resume then redoes the steps since it, as if never stopped.
            self.log(
                f"interrupted at step {self.step}: kept the checkpoint of step "
                f"{self.last_ckpt} with its replay; resume redoes the "
                f"{self.step - self.last_ckpt} steps since, exactly"
            )
            try:
                self._mark_completion(self.last_ckpt, self.ckpt_frames)
            finally:
                self.close()
            return
        with_replay = self.save_replay and not self.mid_episode and not interrupted
        if self.save_replay and not with_replay:
            why = (
                "the budget ended mid-episode"
                if self.stop_reason == "budget"
                else f"the run stopped ({self.stop_reason})"
            )
            self.log(f"replay not saved: {why} (a resume, e.g. with a larger budget, refills it)")
        try:
            if self.validation is not None and self.stop_reason != "interrupted":
                if self.step > self.last_val:
                    self.validate()  # the final policy is a candidate too
                self.validation.close()
            self.checkpoint(with_replay)
            self._mark_completion()
        finally:
            self.close()  # the run is over: the dir is free for the next trainer
        if self.stop_reason != "budget":
            self.log(f"stopped: {self.stop_reason}")
