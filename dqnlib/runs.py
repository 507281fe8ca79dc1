"""A run on disk: atomic writes, the checkpoint, the shippable policy file, the episode log.

Run directory layout (every file written atomically: a temp file, then ``os.replace``)::

    config.json     every hyperparameter and env setting, package versions, the seed
    episodes.csv    one row per finished training episode (see EPISODE_FIELDS)
    checkpoint.pt   online + target weights, optimizer, counters, RNG states (to resume)
    replay.pt       the replay buffer, only when asked for (it can be GBs)
    model.pt        float16 weights of the best and the final policy + what rebuilds the net
    eval.json       evaluation results, where an evaluation ran

>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> atomic_write_text(d / "x.txt", "hello")
>>> (d / "x.txt").read_text()
'hello'
"""

from __future__ import annotations

import csv
import io
import json
import os
import pickle
import platform
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .config import DQNConfig
from .networks import build_qnet

EPISODE_FIELDS = (
    "episode",
    "steps",
    "frames",
    "return",
    "length",
    "epsilon",
    "wall_time",
    "mean_loss",
    "early_stop",
)


class CheckpointError(ValueError):
    """A checkpoint or model file that cannot be used: missing, corrupt, unsafe or mismatched."""


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` so that a crash leaves either the old or the new file, whole."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes 0600 files; a run's files are meant to be shared
        os.replace(tmp, path)
    except BaseException as e:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(e, OSError):  # e.g. a full disk: say which file, and that the old one stays
            raise OSError(
                e.errno,
                f"could not write {path} ({e.strerror or e}); "
                f"the previous {path.name}, if any, is intact",
            ) from e
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def atomic_torch_save(obj: Any, path: str | os.PathLike) -> None:
    """``torch.save`` through :func:`atomic_write_bytes`."""
    buf = io.BytesIO()
    torch.save(obj, buf)
    atomic_write_bytes(path, buf.getvalue())


def save_json(path: str | os.PathLike, obj: Any) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")


def load_json(path: str | os.PathLike) -> Any:
    """The parsed file; ``ValueError`` naming the file if it is not valid JSON."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist")
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: not valid JSON ({e})") from e


def safe_load(path: str | os.PathLike, map_location: Any = "cpu") -> Any:
    """``torch.load(weights_only=True)``: tensors and plain containers only, never code.

    Raises:
        CheckpointError: naming the file, if it is missing, corrupt or holds anything but data.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such file")
    try:
        return torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as e:
        detail = _unpickling_detail(str(e))
        if "Unsupported operand" in detail:  # garbage bytes, not a forbidden object
            raise CheckpointError(f"{path}: corrupt or not a torch file ({detail})") from e
        raise CheckpointError(
            f"{path}: refused to load: it holds objects other than tensors and plain data "
            f"(weights_only=True). Detail: {detail}"
        ) from e
    except Exception as e:  # random bytes also give IndexError, KeyError, ... from the unpickler
        raise CheckpointError(
            f"{path}: corrupt or not a torch file ({type(e).__name__}: {e})"
        ) from e


def _unpickling_detail(message: str) -> str:
    """The informative part of torch's weights_only error: what was refused. Torch's own advice
    (re-run with ``weights_only=False``, i.e. run the file's code) is never passed on."""
    for line in message.splitlines():
        i = line.lower().find("unsupported ")
        if i >= 0:
            return line[i:].split(". Please")[0].strip()
    lines = [
        ln.strip()
        for ln in message.splitlines()
        if ln.strip() and "weights_only" not in ln and "Weights only" not in ln
    ]
    return lines[0] if lines else "unpickling failed"


def to_torch_tree(obj: Any) -> Any:
    """numpy arrays -> tensors, recursively (weights_only loading accepts tensors, not arrays)."""
    if isinstance(obj, np.ndarray):
        return {"__ndarray__": torch.from_numpy(np.ascontiguousarray(obj))}
    if isinstance(obj, dict):
        return {k: to_torch_tree(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return type(obj)(to_torch_tree(v) for v in obj)
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def from_torch_tree(obj: Any) -> Any:
    """Inverse of :func:`to_torch_tree`."""
    if isinstance(obj, dict):
        if set(obj) == {"__ndarray__"}:
            return obj["__ndarray__"].numpy()
        return {k: from_torch_tree(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return type(obj)(from_torch_tree(v) for v in obj)
    return obj


def load_into(module: torch.nn.Module, state: dict, path: str | os.PathLike) -> None:
    """``module.load_state_dict`` with a clear error naming the file and the shape mismatch."""
    try:
        module.load_state_dict(state)
    except RuntimeError as e:
        lines = [ln.strip() for ln in str(e).splitlines() if ln.strip()]
        raise CheckpointError(
            f"{path}: weights do not fit this network ({'; '.join(lines[1:4]) or lines[0]})"
        ) from e


def versions() -> dict[str, str]:
    """Versions of Python and the packages a run depends on."""
    out = {"python": platform.python_version()}
    for name in ("torch", "gymnasium", "numpy", "pymunk", "cv2"):
        try:
            mod = __import__(name)
            out[name] = str(getattr(mod, "__version__", "?"))
        except ImportError:
            pass
    return out


# --- episode log -------------------------------------------------------------------------------


def append_episodes(path: str | os.PathLike, rows: Iterable[dict[str, Any]]) -> None:
    """Append rows to ``episodes.csv`` (header written on creation) and flush to disk."""
    path = Path(path)
    new = not path.exists() or path.stat().st_size == 0
    with open(path, "a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=EPISODE_FIELDS)
        if new:
            w.writeheader()
        for row in rows:
            w.writerow({k: row.get(k, "") for k in EPISODE_FIELDS})
        f.flush()
        os.fsync(f.fileno())


def read_episodes(path: str | os.PathLike) -> list[dict[str, float]]:
    """Rows of an ``episodes.csv`` (or of ``<run_dir>/episodes.csv``) as dicts of numbers."""
    path = Path(path)
    if path.is_dir():
        path = path / "episodes.csv"
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return [
        {k: float(v) if v not in ("", None) else float("nan") for k, v in r.items()} for r in rows
    ]


def truncate_episodes(path: str | os.PathLike, n: int) -> None:
    """Keep the first ``n`` episodes (rows written after the checkpoint are redone on resume)."""
    path = Path(path)
    if not path.exists():
        return
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=EPISODE_FIELDS, lineterminator="\r\n")
    w.writeheader()
    w.writerows(rows[:n])
    atomic_write_text(path, buf.getvalue())


def rolling_mean(values: list[float] | np.ndarray, window: int = 20) -> np.ndarray:
    """Mean of the last ``window`` values at each index (fewer at the start).

    >>> rolling_mean([1, 2, 3, 4], window=2).tolist()
    [1.0, 1.5, 2.5, 3.5]
    """
    v = np.asarray(values, dtype=np.float64)
    c = np.concatenate([[0.0], np.cumsum(v)])
    idx = np.arange(1, len(v) + 1)
    lo = np.maximum(0, idx - window)
    return (c[idx] - c[lo]) / (idx - lo)


# --- the shippable policy ----------------------------------------------------------------------


def half_state(module: torch.nn.Module) -> dict[str, torch.Tensor]:
    """A CPU float16 copy of a module's weights (small enough to commit)."""
    return {k: v.detach().to("cpu", torch.float16).clone() for k, v in module.state_dict().items()}


def save_model(
    path: str | os.PathLike,
    obs_shape: tuple[int, ...],
    n_actions: int,
    config: DQNConfig,
    weights: dict[str, dict[str, torch.Tensor]],
) -> None:
    """Write ``model.pt``: float16 policies by name (e.g. 'best', 'final') and the net's spec."""
    atomic_torch_save(
        {
            "obs_shape": list(obs_shape),
            "n_actions": int(n_actions),
            "config": json.dumps(config.to_dict()),
            "weights": weights,
        },
        path,
    )


class GreedyPolicy:
    """A Q-net that acts greedily (eq. 1), with optional epsilon for evaluation noise."""

    def __init__(self, net: torch.nn.Module, n_actions: int, device: torch.device | str = "cpu"):
        self.net = net.eval()
        self.n_actions = n_actions
        self.device = torch.device(device)

    @torch.no_grad()
    def q_values(self, obs: np.ndarray) -> np.ndarray:
        x = torch.as_tensor(np.asarray(obs), device=self.device).unsqueeze(0)
        return self.net(x)[0].float().cpu().numpy()

    def act(self, obs: np.ndarray, epsilon: float = 0.0, rng: np.random.Generator | None = None):
        if epsilon > 0.0:
            rng = rng if rng is not None else np.random.default_rng()
            if rng.random() < epsilon:
                return int(rng.integers(self.n_actions))
        return int(np.argmax(self.q_values(obs)))

    __call__ = act


MAX_PARAMS = 50_000_000
"""The largest Q-net a model.pt may describe (the Nature-DQN trunk on 84x84 frames has ~1.7M):
a few-KB file whose config says ``hidden=[1000000000]`` must not allocate gigabytes."""

MODEL_KEYS = ("obs_shape", "n_actions", "config", "weights")


def net_shapes(
    obs_shape: tuple[int, ...], n_actions: int, config: DQNConfig, where: str | os.PathLike
) -> dict[str, tuple[int, ...]]:
    """The parameter shapes of the Q-net ``config`` describes, built on torch's meta device (no
    memory is allocated).

    Raises:
        CheckpointError: naming ``where``, if the config gives no net for ``obs_shape`` or one of
            more than ``MAX_PARAMS`` parameters.
    """
    try:
        with torch.device("meta"):
            net = build_qnet(obs_shape, n_actions, config.conv, config.hidden, config.dueling)
    except (RuntimeError, ValueError) as e:
        raise CheckpointError(
            f"{where}: its config gives no network for observations of shape {obs_shape} ({e})"
        ) from e
    n = sum(p.numel() for p in net.parameters())
    if n > MAX_PARAMS:
        raise CheckpointError(
            f"{where}: its config (conv={list(config.conv)}, hidden={list(config.hidden)}) "
            f"describes a network of {n:,} parameters; more than {MAX_PARAMS:,} is refused"
        )
    return {k: tuple(v.shape) for k, v in net.state_dict().items()}


def _model_spec(blob: Any, path: Path) -> tuple[tuple[int, ...], int, DQNConfig]:
    """obs_shape, n_actions and config of a loaded model.pt, each checked."""
    if not isinstance(blob, dict) or any(k not in blob for k in MODEL_KEYS):
        have = sorted(blob) if isinstance(blob, dict) else type(blob).__name__
        raise CheckpointError(f"{path}: not a model file: it needs {list(MODEL_KEYS)}, has {have}")
    shape, n_actions = blob["obs_shape"], blob["n_actions"]
    if not (
        isinstance(shape, list | tuple)
        and 1 <= len(shape) <= 4
        and all(isinstance(d, int) and not isinstance(d, bool) and d >= 1 for d in shape)
    ):
        raise CheckpointError(f"{path}: obs_shape={shape!r} is not a shape")
    if not (isinstance(n_actions, int) and not isinstance(n_actions, bool) and n_actions >= 1):
        raise CheckpointError(f"{path}: n_actions={n_actions!r} is not an action count")
    try:
        cfg = DQNConfig.from_dict(json.loads(blob["config"]))
    except (TypeError, ValueError) as e:  # JSONDecodeError is a ValueError
        raise CheckpointError(f"{path}: its config is not a valid DQNConfig ({e})") from e
    if not isinstance(blob["weights"], dict):
        raise CheckpointError(f"{path}: weights must be a dict of policies by name")
    return tuple(shape), n_actions, cfg


def load_policy(
    path: str | os.PathLike,
    which: str = "best",
    device: torch.device | str | None = None,
    *,
    obs_shape: tuple[int, ...] | None = None,
    n_actions: int | None = None,
) -> GreedyPolicy:
    """Rebuild a policy from ``model.pt`` (or a run directory holding one).

    Everything is checked before the net is built: the file's structure, its config, the size of
    the net it describes (at most ``MAX_PARAMS``), and the weights' shapes.

    Args:
        path: a ``model.pt`` file or its run directory.
        which: 'best' (highest rolling mean during training) or 'final'.
        device: where to run it; default CUDA when present.
        obs_shape, n_actions: those of the env the policy is for (e.g.
            ``env.observation_space.shape``, ``env.action_space.n``); given, a model made for
            another env is refused with a clear error instead of failing inside the net.

    Raises:
        CheckpointError: naming the file, for any of the above.
    """
    from .agent import default_device

    path = Path(path)
    if path.is_dir():
        path = path / "model.pt"
    blob = safe_load(path)
    shape, n, cfg = _model_spec(blob, path)
    if which not in blob["weights"]:
        raise CheckpointError(f"{path}: no policy {which!r}; it holds {sorted(blob['weights'])}")
    if obs_shape is not None and tuple(obs_shape) != shape:
        raise CheckpointError(
            f"{path}: a policy for observations of shape {shape}; this env's are "
            f"{tuple(obs_shape)}: wrong env or env settings"
        )
    if n_actions is not None and int(n_actions) != n:
        raise CheckpointError(
            f"{path}: a policy for {n} actions; this env has {int(n_actions)}: wrong env or "
            "env settings"
        )
    expected = net_shapes(shape, n, cfg, path)
    weights = blob["weights"][which]
    got = (
        {k: tuple(v.shape) for k, v in weights.items() if isinstance(v, torch.Tensor)}
        if isinstance(weights, dict)
        else {}
    )
    if got != expected or len(got) != len(weights):
        wrong = sorted(k for k in set(got) | set(expected) if got.get(k) != expected.get(k))
        raise CheckpointError(
            f"{path}: weights {which!r} do not fit the network its config describes "
            f"(mismatched: {wrong[:4]})"
        )
    dev = torch.device(device) if device is not None else default_device()
    net = build_qnet(shape, n, cfg.conv, cfg.hidden, cfg.dueling)
    state = {k: v.float() for k, v in weights.items()}
    load_into(net, state, path)
    return GreedyPolicy(net.to(dev), n, dev)


TRAIN_SEED_STRIDE = 100_000
"""Training episode e of seed s resets with seed s * TRAIN_SEED_STRIDE + e (evaluation seeds start
at 10**9, so the two never meet)."""


def episode_seed(seed: int, episode: int) -> int:
    """The reset seed of training episode ``episode``: reproducible and resumable."""
    return seed * TRAIN_SEED_STRIDE + episode


def rng_states() -> dict[str, Any]:
    """Python's and torch's global RNG states (CUDA's too, where present)."""
    import random

    states = {"python": random.getstate(), "torch": torch.get_rng_state()}
    if torch.cuda.is_available():
        states["cuda"] = torch.cuda.get_rng_state_all()
    return states


def set_rng_states(states: dict[str, Any]) -> None:
    import random

    v, internal, gauss = states["python"]
    random.setstate((v, tuple(internal), gauss))
    torch.set_rng_state(states["torch"])
    if "cuda" in states and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(states["cuda"])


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
        resume: continue the run in ``run_dir`` from its checkpoint.
        env_config, obs_shape, n_actions: saved in config.json.
        window, stop_at, max_episodes, checkpoint_every, save_replay: see ``train``.
        log: where messages go.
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
    ):
        import time

        self.agent, self.replay, self.config = agent, replay, config
        self.total_steps = total_steps
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.window, self.stop_at, self.max_episodes = window, stop_at, max_episodes
        self.checkpoint_every, self.save_replay, self.log = checkpoint_every, save_replay, log
        self.obs_shape, self.n_actions = tuple(obs_shape), int(n_actions)
        self.step = self.frames = self.episode = 0
        self.wall_offset = 0.0
        self.best_mean, self.best_weights = -np.inf, None
        self.episodes: list[dict[str, float]] = []
        self.stop_reason = "budget"
        self.mid_episode = False  # replay's last transition neither terminated nor truncated
        self._new_episode()
        if self.run_dir is not None:
            self._open(resume, env_config)
        self.last_ckpt = self.step
        self._t0 = time.perf_counter()

    # ------------------------------------------------------------------ the run directory
    @property
    def ckpt_path(self) -> Path | None:
        return self.run_dir / "checkpoint.pt" if self.run_dir is not None else None

    def _open(self, resume: bool, env_config: dict[str, Any] | None) -> None:
        c, run_dir = self.config, self.run_dir
        run_dir.mkdir(parents=True, exist_ok=True)
        meta = {
            "dqn": c.to_dict(),
            "env": env_config or {},
            "obs_shape": list(self.obs_shape),
            "n_actions": self.n_actions,
            "seed": c.seed,
            "total_steps": self.total_steps,
            "versions": versions(),
        }
        if resume:
            saved = self._resume(meta)
            meta["total_steps"] = max(self.total_steps, saved.get("total_steps", 0))
        elif self.ckpt_path.exists() or (run_dir / "episodes.csv").exists():
            raise FileExistsError(
                f"{run_dir} already holds a run; pass resume=True to continue it or pick a new dir"
            )
        save_json(run_dir / "config.json", meta)

    def _resume(self, meta: dict[str, Any]) -> dict[str, Any]:
        run_dir, ckpt_path, agent = self.run_dir, self.ckpt_path, self.agent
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
        self.step, self.frames, self.episode = ck["step"], ck["frames"], ck["episode"]
        self.wall_offset = ck["wall_time"]
        self.best_mean = ck["best_mean"]
        self.best_weights = ck.get("best_weights")
        set_rng_states(ck["rng"])
        truncate_episodes(run_dir / "episodes.csv", self.episode)
        self.episodes = read_episodes(run_dir) if self.episode else []
        replay_path = run_dir / "replay.pt"
        where = f"resumed at step {self.step}, episode {self.episode}"
        if ck.get("replay_saved") and replay_path.exists():
            self.replay.load_state_dict(from_torch_tree(safe_load(replay_path)))
            self.log(f"{where}; replay restored ({len(self.replay)})")
        else:
            self.log(
                f"{where}; replay was not saved: refilling "
                f"{self.config.learning_starts} transitions before updates continue"
            )
        return saved

    def wall_time(self) -> float:
        import time

        return self.wall_offset + time.perf_counter() - self._t0

    def checkpoint(self, with_replay: bool) -> None:
        """checkpoint.pt (everything to resume), replay.pt if asked, and model.pt."""
        if self.ckpt_path is None:
            return
        agent = self.agent
        if with_replay:
            atomic_torch_save(to_torch_tree(self.replay.state_dict()), self.run_dir / "replay.pt")
        atomic_torch_save(
            {
                "agent": agent.state_dict(),
                "step": self.step,
                "frames": self.frames,
                "episode": self.episode,
                "wall_time": self.wall_time(),
                "best_mean": self.best_mean,
                "best_weights": self.best_weights,
                "rng": rng_states(),
                "replay_saved": with_replay,
            },
            self.ckpt_path,
        )
        final = half_state(agent.online)
        save_model(
            self.run_dir / "model.pt",
            self.obs_shape,
            agent.n_actions,
            self.config,
            {"final": final, "best": self.best_weights or final},
        )

    # ------------------------------------------------------------------ the loop's calls
    def _new_episode(self) -> None:
        self.ep_return, self.ep_len, self.ep_losses, self.ep_early = 0.0, 0, [], False

    def start(self, env) -> Any:
        """Reset ``env`` for the run's next episode (its seed follows from the episode count)."""
        obs, _ = env.reset(seed=episode_seed(self.config.seed, self.episode))
        return obs

    def should_update(self, replay_len: int) -> bool:
        """Update at this step? (``train_every`` steps apart, once ``learning_starts`` are in.)

        Called before the step's transition is stored (the env is still stepping it), with the
        step counter not yet advanced: the update of step t sees the t - 1 transitions before it.
        """
        c = self.config
        return replay_len >= c.learning_starts and (self.step + 1) % c.train_every == 0

    def log_loss(self, loss: float) -> bool:
        """Record an update's loss; False (and ``stop_reason`` set) if it is not finite."""
        if not np.isfinite(loss):
            self.stop_reason = f"non-finite loss ({loss}) at step {self.step + 1}"
            self.log(f"stopping: {self.stop_reason}; the last checkpoint is kept as it was")
            return False
        self.ep_losses.append(loss)
        return True

    def record_step(self, reward: float, terminated: bool, truncated: bool, info: dict) -> None:
        """Count one agent step of the current episode."""
        self.mid_episode = not (terminated or truncated)
        self.step += 1
        self.frames += int(info.get("frames", 1))
        self.ep_return += float(reward)
        self.ep_len += 1
        self.ep_early = self.ep_early or bool(info.get("early_stop", False))

    def end_episode(self, epsilon: float) -> dict[str, Any] | None:
        """Log the finished episode, update the rolling mean and best weights, checkpoint when
        due. Returns the logged row, or None when a stop condition (goal, max episodes) fired."""
        row = {
            "episode": self.episode,
            "steps": self.step,
            "frames": self.frames,
            "return": self.ep_return,
            "length": self.ep_len,
            "epsilon": epsilon,
            "wall_time": round(self.wall_time(), 3),
            "mean_loss": float(np.mean(self.ep_losses)) if self.ep_losses else float("nan"),
            "early_stop": int(self.ep_early),
        }
        self.episodes.append(row)
        self.episode += 1
        if self.run_dir is not None:
            append_episodes(self.run_dir / "episodes.csv", [row])
        recent = [e["return"] for e in self.episodes[-self.window :]]
        self.mean = float(np.mean(recent))
        full = len(recent) == self.window
        if full and self.mean > self.best_mean:
            self.best_mean, self.best_weights = self.mean, half_state(self.agent.online)
        if self.step - self.last_ckpt >= self.checkpoint_every:
            self.checkpoint(self.save_replay)
            self.last_ckpt = self.step
        self._new_episode()
        if self.stop_at is not None and full and self.mean > self.stop_at:
            self.stop_reason = f"goal: mean of last {self.window} returns {self.mean:.1f} > "
            self.stop_reason += f"{self.stop_at}"
            return None
        if self.max_episodes is not None and self.episode >= self.max_episodes:
            self.stop_reason = f"max_episodes ({self.max_episodes})"
            return None
        return row

    def interrupted(self) -> None:
        self.stop_reason = "interrupted"
        self.log(
            f"interrupted at step {self.step}: saving a checkpoint (the unfinished episode is "
            "dropped)"
        )

    def failed(self) -> None:
        if self.ckpt_path is not None and self.last_ckpt > 0:
            self.log(f"error at step {self.step}: the checkpoint of step {self.last_ckpt} is kept")

    def finish(self) -> None:
        """The closing checkpoint. Replay is saved only at an episode boundary: a resumed run
        starts a new episode, which a buffer holding half an episode (budget or Ctrl-C
        mid-episode) would refuse to chain onto."""
        with_replay = (
            self.save_replay and not self.mid_episode and self.stop_reason != "interrupted"
        )
        if self.save_replay and not with_replay:
            self.log(
                "replay not saved: the run stopped mid-episode or was interrupted (resume "
                "refills it)"
            )
        self.checkpoint(with_replay)
        if self.stop_reason != "budget":
            self.log(f"stopped: {self.stop_reason}")
