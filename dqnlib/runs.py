"""A run on disk: atomic writes, the checkpoint, the shippable policy file, the episode log.

Run directory layout (every file written atomically: a temp file, then ``os.replace``)::

    config.json     every hyperparameter and env setting, package versions, the seed
    episodes.csv    one row per finished training episode (see EPISODE_FIELDS)
    checkpoint.pt   online + target weights, optimizer, counters, RNG states (to resume)
    replay-*.pt     the replay buffer, only when asked for: its counters and RNG state, and
                    for its large arrays the chunk files that hold them; checkpoint.pt names
                    the one that belongs to it, so a kill between the two writes is harmless
    replay_chunks/  those chunks (content-addressed: a checkpoint writes only the chunks that
                    changed since the last one, not the GBs of the whole ring)
    .lock           fcntl.flock-ed by the training process (one trainer per dir), its pid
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
import hashlib
import io
import json
import os
import pickle
import platform
import secrets
import shutil
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from . import kernels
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
"""episodes.csv's columns. ``early_stop``: 0 the episode ran to its end, 1 the negative-reward
stop cut it (NegativeRewardTermination), 2 the car left a tile behind (TileSkipTermination)."""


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
        pause_for_tests(f"atomic-write:{path.name}")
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


def json_text(obj: Any, indent: int = 2) -> str:
    """JSON with one object key per line and every list that holds no object on one line.

    An evaluation's per-episode lists (seeds, returns, poses) take a line each rather than a
    line per number, about a third of ``json.dumps(obj, indent=2)``; the data is the same.

    >>> print(json_text({"n": 2, "returns": [1.5, -2.0], "poses": [[0, 1], [2, 3]], "s": {}}))
    {
      "n": 2,
      "returns": [1.5, -2.0],
      "poses": [[0, 1], [2, 3]],
      "s": {}
    }
    >>> print(json_text([{"a": 1}, {"b": [True, None]}]))
    [
      {
        "a": 1
      },
      {
        "b": [true, null]
      }
    ]
    """

    def holds_object(x: Any) -> bool:
        if isinstance(x, dict):
            return True
        return isinstance(x, list | tuple) and any(holds_object(v) for v in x)

    def dump(x: Any, level: int) -> str:
        pad, inner = " " * indent * level, " " * indent * (level + 1)
        if isinstance(x, dict) and x:
            # a key as json.dumps writes it: 1 -> "1", True -> "true", None -> "null"
            items = [f"{inner}{json.dumps(k if isinstance(k, str) else json.dumps(k))}: "
                     f"{dump(v, level + 1)}" for k, v in x.items()]  # fmt: skip
            return "{\n" + ",\n".join(items) + "\n" + pad + "}"
        if isinstance(x, list | tuple) and holds_object(x):
            return "[\n" + ",\n".join(inner + dump(v, level + 1) for v in x) + "\n" + pad + "]"
        return json.dumps(x)

    return dump(obj, 0)


def save_json(path: str | os.PathLike, obj: Any) -> None:
    atomic_write_text(path, json_text(obj) + "\n")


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


REPLAY_CHUNKS = "replay_chunks"
"""The directory (in a run dir) of the replay's content-addressed array chunks."""
CHUNK_BYTES = 16 << 20
"""Arrays of a replay state at least this large are stored in chunks of about this size."""


def _chunk_name(part: np.ndarray) -> str:
    """A chunk's file name: sha256 of its dtype, shape and bytes (equal names, equal arrays)."""
    h = hashlib.sha256(f"{part.dtype.str}{part.shape}".encode())
    h.update(memoryview(np.ascontiguousarray(part)).cast("B"))
    return f"{h.hexdigest()[:40]}.npy"


def save_replay_state(state: dict[str, Any], run_dir: str | os.PathLike, name: str) -> None:
    """Write a replay buffer's ``state_dict`` as ``run_dir/name``: its small entries, and for
    each array of at least CHUNK_BYTES the names of the chunk files (row blocks of about that
    size, under ``run_dir/replay_chunks/``, named by their content) that hold it. A chunk that
    is on disk already is not written again: a replay ring changes only where it was written
    since the last checkpoint, so a checkpoint writes that part, not the whole GBs. Every file
    is written atomically and a chunk is never changed, so a kill at any point leaves the
    previous replay file whole with all its chunks (``TrainingRun._remove_replays`` removes
    the chunks no kept replay file names). The arrays are read in place (no copy)."""
    run_dir = Path(run_dir)
    chunk_dir = run_dir / REPLAY_CHUNKS
    out: dict[str, Any] = {}
    for key, v in state.items():
        if not (isinstance(v, np.ndarray) and v.ndim >= 1 and v.nbytes >= CHUNK_BYTES):
            out[key] = v
            continue
        rows = max(1, CHUNK_BYTES // max(1, v[:1].nbytes))
        names = []
        for i in range(0, len(v), rows):
            part = v[i : i + rows]
            chunk = _chunk_name(part)
            if not (chunk_dir / chunk).is_file():
                buf = io.BytesIO()
                np.save(buf, np.ascontiguousarray(part), allow_pickle=False)
                atomic_write_bytes(chunk_dir / chunk, buf.getvalue())
            names.append(chunk)
        out[key] = {"__chunks__": names, "dtype": v.dtype.str, "shape": list(v.shape)}
    atomic_torch_save(to_torch_tree(out), run_dir / name)


def replay_chunks_of(path: str | os.PathLike) -> set[str]:
    """The chunk files a replay file (save_replay_state's) names; none for an older, whole one."""
    tree = safe_load(path)
    return {c for v in tree.values() if isinstance(v, dict) and "__chunks__" in v
            for c in v["__chunks__"]}  # fmt: skip


def load_replay_state(run_dir: str | os.PathLike, name: str) -> dict[str, Any]:
    """The ``state_dict`` that save_replay_state wrote as ``run_dir/name`` (or an older replay
    file holding the whole arrays), each chunk checked against its content name.

    Raises:
        CheckpointError: a chunk missing, unreadable, or not what its name says.
    """
    run_dir = Path(run_dir)
    state = from_torch_tree(safe_load(run_dir / name))
    for key, v in list(state.items()):
        if not (isinstance(v, dict) and "__chunks__" in v):
            continue
        arr = np.empty(tuple(v["shape"]), dtype=np.dtype(v["dtype"]))
        at = 0
        for chunk in v["__chunks__"]:
            path = run_dir / REPLAY_CHUNKS / chunk
            try:
                part = np.load(path, allow_pickle=False)
            except (OSError, ValueError) as e:
                raise CheckpointError(f"{run_dir / name}: chunk {chunk} of {key!r}: {e}") from e
            if _chunk_name(part) != chunk or at + len(part) > len(arr):
                raise CheckpointError(f"{path}: not the chunk of {key!r} its name says")
            arr[at : at + len(part)] = part
            at += len(part)
        if at != len(arr):
            raise CheckpointError(f"{run_dir / name}: the chunks of {key!r} hold {at} of "
                                  f"{len(arr)} rows")  # fmt: skip
        state[key] = arr
    return state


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
    append_rows(path, rows, EPISODE_FIELDS)


def append_rows(path: str | os.PathLike, rows: Iterable[dict[str, Any]], fields) -> None:
    """Append rows to a CSV log with the given columns (header on creation), flushed."""
    path = Path(path)
    new = not path.exists() or path.stat().st_size == 0
    with open(path, "a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(fields))
        if new:
            w.writeheader()
        for row in rows:
            w.writerow({k: row.get(k, "") for k in fields})
        f.flush()
        os.fsync(f.fileno())


def truncate_rows(path: str | os.PathLike, keep) -> None:
    """Keep the rows of a CSV log for which ``keep(row)`` is true (resume redoes the rest)."""
    path = Path(path)
    if not path.exists():
        return
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        fields, rows = reader.fieldnames or [], list(reader)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=fields, lineterminator="\r\n")
    w.writeheader()
    w.writerows(r for r in rows if keep(r))
    atomic_write_text(path, buf.getvalue())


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
    final_at: dict[str, int] | None = None,
) -> None:
    """Write ``model.pt``: float16 policies by name (e.g. 'best', 'final') and the net's spec.
    ``final_at``: the counters ('step', 'frames') the 'final' weights belong to, so that a run
    whose checkpoint.pt is lost (a crash, a machine gone) can still go on from model.pt."""
    blob = {
        "obs_shape": list(obs_shape),
        "n_actions": int(n_actions),
        "config": json.dumps(config.to_dict()),
        "weights": weights,
    }
    if final_at is not None:
        blob["final_at"] = {"step": int(final_at["step"]), "frames": int(final_at["frames"])}
    atomic_torch_save(blob, path)


class GreedyPolicy:
    """A Q-net that acts greedily (eq. 1), with optional epsilon for evaluation noise."""

    def __init__(
        self, net: torch.nn.Module, n_actions: int, device: torch.device | str | None = None
    ):
        self.net = net.eval()
        self.n_actions = n_actions
        # None: where the net's weights are (a CUDA net gets CUDA inputs)
        self.device = torch.device(device) if device is not None else next(net.parameters()).device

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
            net = build_qnet(obs_shape, n_actions, config.conv, config.hidden, config.dueling,
                             config.map_conv, config.dropout)  # fmt: skip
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
        which: 'best' (the best validated policy, or without validation the highest rolling
            mean of training returns) or 'final'.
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
    net = build_qnet(shape, n, cfg.conv, cfg.hidden, cfg.dueling, cfg.map_conv, cfg.dropout)
    state = {k: v.float() for k, v in weights.items()}
    load_into(net, state, path)
    return GreedyPolicy(net.to(dev).eval(), n, dev)


# --- the run directory: one trainer at a time, no stale files -----------------------------------

LOCK_NAME = ".lock"
"""The lock file of a run dir: ``fcntl.flock``-ed by the training process, holding its pid."""

TRAINER_FILES = ("config.json", "episodes.csv", "checkpoint.pt", "model.pt")
"""The files ``train`` writes (plus ``replay-*.pt``); ``--overwrite`` also removes ``eval*.json``
(the evaluation of a policy that is being replaced)."""


class RunLockedError(OSError):
    """The run dir is locked by another training process (its pid is in the message)."""


_LOCK_FDS: set[int] = set()


def _close_locks_in_child() -> None:
    # A forked child (e.g. the env worker) must not keep the parent's lock alive: closing its
    # copy of the descriptor leaves the parent's lock in place (flock locks belong to the open
    # file, which the parent still holds).
    for fd in list(_LOCK_FDS):
        try:
            os.close(fd)
        except OSError:
            pass
    _LOCK_FDS.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_close_locks_in_child)


def lock_run_dir(run_dir: str | os.PathLike) -> int | None:
    """Take the exclusive lock of ``run_dir`` (created if needed) for this process.

    Returns the lock's file descriptor, for :func:`unlock_run_dir` (None where ``fcntl`` is
    missing, e.g. Windows: no lock). The kernel drops the lock when the process dies, however
    it dies, so a killed run never leaves its dir locked.

    Raises:
        RunLockedError: another process holds it; the message names that process's pid.
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not on Linux/macOS
        return None
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    fd = os.open(run_dir / LOCK_NAME, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BaseException as e:
        if not isinstance(e, BlockingIOError):  # not "held by another process": as it is
            os.close(fd)
            raise
        try:
            pid = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
        finally:
            os.close(fd)
        raise RunLockedError(
            f"{run_dir} is in use by another training process (pid {pid}); wait for it to "
            "end or stop it, then --resume",
        ) from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    _LOCK_FDS.add(fd)
    return fd


def unlock_run_dir(fd: int | None) -> None:
    """Release a lock taken by :func:`lock_run_dir` (the lock file stays, harmless)."""
    if fd is not None and fd in _LOCK_FDS:
        _LOCK_FDS.discard(fd)
        os.close(fd)


def run_dir_is_locked(run_dir: str | os.PathLike) -> bool:
    """Whether another process holds ``run_dir``'s lock now (a training is running there)."""
    path = Path(run_dir) / LOCK_NAME
    if not path.exists():
        return False
    try:
        import fcntl
    except ImportError:  # pragma: no cover
        return False
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_CLOEXEC", 0))
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)  # closing drops the shared lock we may have taken
    return False


def _is_trainer_temp(name: str) -> bool:
    """A temp file of :func:`atomic_write_bytes` for one of the trainer's files."""
    if not (name.startswith(".") and name.endswith(".tmp")):
        return False
    return name.startswith(tuple(f".{f}." for f in TRAINER_FILES) + (".replay",))


def remove_stale_temp_files(run_dir: str | os.PathLike) -> list[str]:
    """Remove the temp files a killed trainer left in ``run_dir`` (call with the lock held)."""
    removed = []
    for p in sorted(Path(run_dir).iterdir()):
        if p.is_file() and _is_trainer_temp(p.name):
            p.unlink()
            removed.append(p.name)
    return removed


def run_dir_contents(run_dir: str | os.PathLike) -> list[str]:
    """What ``run_dir`` holds, apart from its lock file and the trainer's temp files."""
    d = Path(run_dir)
    if not d.is_dir():
        return []
    return sorted(
        p.name for p in d.iterdir() if p.name != LOCK_NAME and not _is_trainer_temp(p.name)
    )


def remove_run_files(run_dir: str | os.PathLike) -> list[str]:
    """``--overwrite``: remove a run's own files (those ``train`` and ``eval`` write), nothing
    else."""
    removed = []
    for p in sorted(Path(run_dir).iterdir()):
        ours = p.name in TRAINER_FILES or p.name == "replay.pt"
        ours = ours or (p.name.startswith("replay-") and p.name.endswith(".pt"))
        ours = ours or (p.name.startswith("eval") and p.name.endswith(".json"))
        if p.is_file() and ours:
            p.unlink()
            removed.append(p.name)
        elif p.is_dir() and p.name == REPLAY_CHUNKS:
            shutil.rmtree(p)
            removed.append(p.name)
    return removed


_PAUSES: dict[str, int] = {}


def pause_for_tests(point: str) -> None:
    """A hook for kill tests; nothing happens unless ``DQNLIB_TEST_PAUSE`` names ``point``.

    Then its ``DQNLIB_TEST_PAUSE_AT``-th pass (default the first) writes the pid to the file
    ``DQNLIB_TEST_PAUSE_FILE`` and sleeps until the process is killed, so a test can kill it at
    exactly that point. Points: ``atomic-write:<file name>`` (temp file written, not yet renamed)
    and ``replay-saved`` (a checkpoint's replay written, its checkpoint.pt not yet).
    """
    if os.environ.get("DQNLIB_TEST_PAUSE") != point:
        return
    _PAUSES[point] = _PAUSES.get(point, 0) + 1
    if _PAUSES[point] != int(os.environ.get("DQNLIB_TEST_PAUSE_AT", "1")):
        return
    import time

    Path(os.environ["DQNLIB_TEST_PAUSE_FILE"]).write_text(f"{os.getpid()}\n")
    while True:
        time.sleep(1)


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
        resume: continue the run in ``run_dir`` from its checkpoint; without checkpoint.pt (a
            fresh clone of a stopped run's committed files), from model.pt's 'final' weights and
            the logs (``_resume_from_model``: not exact; a run killed mid-way goes back to
            the step model.pt's 'final' weights record); a dir whose run was killed before its
            first checkpoint starts over from step 0.
        overwrite: start afresh in a ``run_dir`` that holds files (the run's own are removed);
            without it (or ``resume``) a non-empty dir is refused.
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
        overwrite: bool = False,
        validation=None,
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
        # Validation (dqnlib.evaluate.Validation): picks the policy "best" when given.
        self.validation = validation
        self.best_val, self.best_val_weights, self.last_val = -np.inf, None, 0
        self.episodes: list[dict[str, float]] = []
        self.stop_reason = "budget"
        self.mid_episode = False  # replay's last transition neither terminated nor truncated
        self.ckpt_replay: str | None = None  # the replay file the current checkpoint.pt names
        self._resume_from: str | None = None  # "model.pt": resumed without checkpoint.pt
        self.ckpt_frames = 0
        self._new_episode()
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
        keep_replay = None
        if resume:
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
            truncate_episodes(run_dir / "episodes.csv", self.episode)
            self.episodes = read_episodes(run_dir) if self.episode else []
            truncate_rows(run_dir / "validation.csv", lambda r: int(r["steps"]) <= self.step)
        self._remove_replays(keep=keep_replay)
        self.ckpt_replay = keep_replay  # the replay file checkpoint.pt names (None: none)
        self.ckpt_frames = self.frames
        save_json(run_dir / "config.json", meta)

    CHECKPOINT_KEYS = ("agent", "step", "frames", "episode", "wall_time", "best_mean", "rng")

    def _resume(self, meta: dict[str, Any]) -> tuple[dict[str, Any], str | None]:
        """Load the checkpoint (and its replay) into memory; nothing on disk changes here.
        Returns the saved config.json and the name of the replay file restored (or None)."""
        run_dir, ckpt_path, agent = self.run_dir, self.ckpt_path, self.agent
        config_path = run_dir / "config.json"
        if not config_path.exists():
            raise CheckpointError(f"{ckpt_path}: nothing to resume from (no checkpoint)")
        saved = load_json(config_path)
        if not (isinstance(saved, dict) and isinstance(saved.get("dqn"), dict)):
            raise ValueError(f"{config_path}: not a run's config.json (no 'dqn' block)")
        # Compare as JSON sees them: tuples (conv, hidden) come back from config.json as lists.
        now = json.loads(json.dumps({"dqn": meta["dqn"], "env": meta["env"]}))
        # A field added since the run was saved compares as its default.
        defaults = json.loads(json.dumps(DQNConfig().to_dict()))
        saved_dqn = {**defaults, **saved["dqn"]}
        diff = sorted(
            k
            for k in set(saved_dqn) | set(now["dqn"])
            if k != "extra" and saved_dqn.get(k) != now["dqn"].get(k)
        )
        if diff or saved.get("env", {}) != now["env"]:
            raise ValueError(
                f"{run_dir}: config differs from the saved run in {diff or ['env']}; "
                "resume with the same config or start a new run directory"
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
        ck = safe_load(ckpt_path, map_location=agent.device)
        missing = [k for k in self.CHECKPOINT_KEYS if not (isinstance(ck, dict) and k in ck)]
        if missing:
            raise CheckpointError(f"{ckpt_path}: incomplete checkpoint: missing {missing}")
        # The replay file this checkpoint names (older checkpoints: replay.pt).
        replay_file = ck.get("replay_file") or ("replay.pt" if ck.get("replay_saved") else None)
        replay_state = None
        if replay_file is not None and (run_dir / replay_file).exists():
            replay_state = load_replay_state(run_dir, replay_file)
        try:
            agent.load_state_dict(ck["agent"])
        except RuntimeError as e:
            load_into(agent.online, ck["agent"]["online"], ckpt_path)  # clear error
            raise CheckpointError(f"{ckpt_path}: {e}") from e
        except (KeyError, TypeError, ValueError) as e:
            raise CheckpointError(f"{ckpt_path}: incomplete agent state ({e!r})") from e
        if replay_state is not None:
            try:
                self.replay.load_state_dict(replay_state)
            except (KeyError, TypeError, ValueError) as e:
                raise CheckpointError(
                    f"{run_dir / replay_file}: does not fit this replay buffer ({e})"
                ) from e
        try:
            set_rng_states(ck["rng"])
        except (KeyError, TypeError, ValueError, RuntimeError) as e:
            raise CheckpointError(f"{ckpt_path}: unusable RNG states ({e!r})") from e
        self.step, self.frames, self.episode = ck["step"], ck["frames"], ck["episode"]
        self.wall_offset = ck["wall_time"]
        self.best_mean = ck["best_mean"]
        self.best_weights = ck.get("best_weights")
        self.best_val = ck.get("best_val", -np.inf)
        self.best_val_weights = ck.get("best_val_weights")
        self.last_val = ck.get("last_val", 0)
        where = f"resumed at step {self.step}, episode {self.episode}"
        if replay_state is not None:
            self.log(f"{where}; replay restored ({len(self.replay)})")
            self._resume_kind = "restored"
            return saved, replay_file
        self._resume_kind = "refilled"
        self.log(
            f"{where}; replay was not saved: refilling "
            f"{self.config.learning_starts} transitions before updates continue"
        )
        return saved, None

    def _resume_from_model(self, saved: dict[str, Any]) -> bool:
        """Continue a stopped run whose checkpoint.pt is gone (a fresh clone of its committed
        files) from what it committed: model.pt's 'final' float16 weights (online, and the
        target a copy of them), 'best' / 'best_train', and the counters (model.pt's
        ``final_at``, else config.json's ``steps_done``) and best scores read back from
        episodes.csv and validation.csv (rows past the step are dropped). Not exact: the optimizer's
        moments start again, the RNGs are seeded from (seed, step), and the replay refills.
        False (nothing changed) where the files do not allow it."""
        run_dir, agent, c = self.run_dir, self.agent, self.config
        steps, frames = saved.get("steps_done"), saved.get("frames_done")
        last = (saved.get("resumes") or [{}])[-1]
        if steps is None and isinstance(last, dict) and last.get("from") == "model.pt":
            # killed after such a resume, before its first checkpoint: model.pt is unchanged
            steps, frames = last.get("step"), last.get("frames")
        model_path = run_dir / "model.pt"
        if not model_path.exists():
            return False
        blob = safe_load(model_path)
        at = blob.get("final_at") if isinstance(blob, dict) else None
        if (isinstance(at, dict) and isinstance(at.get("step"), int)
                and isinstance(at.get("frames"), int)):  # fmt: skip
            # The counters saved with the weights themselves: a run killed mid-way (no
            # steps_done in config.json, its logs run on past the checkpoint) goes back there.
            if steps is not None and steps != at["step"]:
                self.log(f"{model_path}: its final weights are from step {at['step']}, "
                         f"config.json says {steps}: going on from {at['step']}")  # fmt: skip
            steps, frames = at["step"], at["frames"]
        if not (isinstance(steps, int) and steps > 0 and isinstance(frames, int)):
            return False
        weights = (blob.get("weights") if isinstance(blob, dict) else None) or {}
        if "final" not in weights:
            self.log(f"{model_path}: no 'final' weights to continue from")
            return False
        rows = [r for r in (read_episodes(run_dir) if (run_dir / "episodes.csv").exists()
                            else []) if r["steps"] <= steps]  # fmt: skip
        load_into(agent.online, weights["final"], model_path)
        agent.target.load_state_dict(agent.online.state_dict())
        agent.updates = 0
        agent.rng = np.random.default_rng([c.seed, steps])
        seed = c.seed * 1_000_003 + steps
        import random

        random.seed(seed)
        torch.manual_seed(seed)
        self.step, self.frames, self.episode = steps, frames, len(rows)
        self.episodes = rows
        self.wall_offset = rows[-1]["wall_time"] if rows else 0.0
        returns = [r["return"] for r in rows]
        means = [np.mean(returns[i - self.window : i])
                 for i in range(self.window, len(returns) + 1)]  # fmt: skip
        if means and ("best_train" in weights or self.validation is None):
            self.best_mean = float(max(means))
            self.best_weights = weights.get("best_train", weights.get("best"))
        val = run_dir / "validation.csv"
        if self.validation is not None and val.exists():
            with open(val, newline="") as f:
                vrows = [r for r in csv.DictReader(f) if int(r["steps"]) <= steps]
            if vrows:
                from .evaluate import validation_score

                select = getattr(self.validation, "select", "return")
                scores = [validation_score(float(r["mean"]), float(r.get("success") or 0), select)
                          for r in vrows]  # fmt: skip
                self.best_val, self.best_val_weights = max(scores), weights.get("best")
                self.last_val = int(vrows[-1]["steps"])
        self.log(
            f"{self.ckpt_path.name} is missing: continuing at step {steps}, episode "
            f"{self.episode} from {model_path.name}'s final float16 weights (target copied, "
            f"optimizer new, replay refilled with {c.learning_starts} transitions first): "
            "not an exact resume"
        )
        return True

    def _remove_replays(self, keep: str | None) -> None:
        """Remove replay files other than ``keep`` (the one the current checkpoint names), and
        the chunks (and chunk temp files) that ``keep`` does not name."""
        for p in self.run_dir.iterdir():
            is_replay = p.name == "replay.pt" or (
                p.name.startswith("replay-") and p.name.endswith(".pt")
            )
            if is_replay and p.name != keep:
                p.unlink()
        chunk_dir = self.run_dir / REPLAY_CHUNKS
        if chunk_dir.is_dir():
            kept = replay_chunks_of(self.run_dir / keep) if keep else set()
            for p in chunk_dir.iterdir():
                if p.name not in kept:
                    p.unlink()
            if not kept:
                chunk_dir.rmdir()

    def close(self) -> None:
        """Release the run dir's lock (idempotent)."""
        unlock_run_dir(self._lock)
        self._lock = None

    def wall_time(self) -> float:
        import time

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
            },
            self.ckpt_path,
        )
        self._remove_replays(keep=replay_file)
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
        if (self.step + 1) % c.train_every != 0:
            return False
        if replay_len >= c.learning_starts:
            return True
        # A frame buffer whose frame ring wraps first (very short episodes) evicts transitions
        # before it holds learning_starts sampleable ones, and may never get there: once it
        # evicts it is as full as it gets, so warm-up is over.
        evicting = getattr(self.replay, "num_added", replay_len) > replay_len
        if not (evicting and replay_len >= c.batch_size):
            return False
        if not self._short_replay_logged:
            self._short_replay_logged = True
            self.log(
                f"replay holds at most ~{replay_len} sampleable transitions (short episodes), "
                f"fewer than learning_starts={c.learning_starts}: updates start now"
            )
        return True

    def log_loss(self, loss: float) -> bool:
        """Record an update's loss; False (and ``stop_reason`` set) if it is not finite."""
        if not np.isfinite(loss):
            self.stop_reason = f"non-finite loss ({loss}) at step {self.step + 1}"
            self.log(f"stopping: {self.stop_reason}; the last checkpoint is kept as it was")
            self.close()  # the run ends here, writing nothing more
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
        stop = 2 if info.get("tile_skip") else int(bool(info.get("early_stop", False)))
        self.ep_early = self.ep_early or stop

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
        if self.validation is not None and self.step - self.last_val >= self.validation.every:
            self.validate()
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
