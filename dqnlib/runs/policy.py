"""The shippable policy: ``model.pt`` (float16 weights + what rebuilds the net), checked before
anything is built, and :class:`GreedyPolicy`, the net that acts on it."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..config import DQNConfig
from ..networks import default_device
from .files import CheckpointError, atomic_torch_save, load_into, load_json, safe_load

MAX_PARAMS = 50_000_000
"""The largest Q-net a model.pt may describe (the Nature-DQN trunk on 84x84 frames has ~1.7M):
a few-KB file whose config says ``hidden=[1000000000]`` must not allocate gigabytes."""

MODEL_KEYS = ("obs_shape", "n_actions", "config", "weights")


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
        self.record: dict[str, Any] | None = None
        """What an evaluation of it records (:func:`load_policy` sets it): model.pt's step and
        the sha256 of the weights, by policy name."""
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
            net = config.build_qnet(obs_shape, n_actions)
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
    net = cfg.build_qnet(shape, n)
    state = {k: v.float() for k, v in weights.items()}
    load_into(net, state, path)
    policy = GreedyPolicy(net.to(dev).eval(), n, dev)
    policy.record = {"step": _saved_at(blob), "sha256": {which: weights_digest(weights)}}
    return policy


# --- what an evaluation evaluated ------------------------------------------------------------

EVAL_RECORD = "evaluated"
"""The key of an eval file that records the policies it evaluated (see :func:`policy_record`)."""


def weights_digest(weights: dict[str, torch.Tensor]) -> str:
    """sha256 of a policy's weights: each tensor's name, dtype, shape and bytes, by name."""
    h = hashlib.sha256()
    for k in sorted(weights):
        t = weights[k].detach().cpu().contiguous()
        h.update(f"{k}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


def policy_record(model_path: str | os.PathLike, policies: list[str] | tuple[str, ...]
                  ) -> dict[str, Any]:  # fmt: skip
    """What an evaluation of ``policies`` of ``model_path`` records in its file: the step
    model.pt was saved at (its 'final' weights' ``final_at``; None for an older file) and the
    sha256 of each policy's weights (:func:`weights_digest`)."""
    blob = safe_load(model_path)
    weights = blob.get("weights") if isinstance(blob, dict) else None
    missing = [p for p in policies if not (isinstance(weights, dict) and p in weights)]
    if missing:
        raise CheckpointError(f"{model_path}: no policy {missing[0]!r} to record")
    return {"step": _saved_at(blob), "sha256": {p: weights_digest(weights[p]) for p in policies}}


def _saved_at(blob: Any) -> int | None:
    """The step a loaded model.pt was saved at (None: an older file that does not say)."""
    at = blob.get("final_at") if isinstance(blob, dict) else None
    return at.get("step") if isinstance(at, dict) else None


def stale_evaluation(run_dir: str | os.PathLike, name: str) -> str | None:
    """Why ``run_dir/name`` (an eval file) no longer describes the run's model.pt (another
    step, other weights, an unreadable file), or None. An eval file without a record (written
    before evaluations recorded their policy), or a run whose model.pt was removed, has
    nothing to compare and counts as describing it."""
    run_dir = Path(run_dir)
    try:
        record = load_json(run_dir / name).get(EVAL_RECORD)
    except (OSError, ValueError, AttributeError):
        return f"{name} unreadable"
    model = run_dir / "model.pt"
    if not isinstance(record, dict) or not model.exists():
        return None
    try:
        blob = safe_load(model)
    except CheckpointError:
        return f"{name}: model.pt unreadable"
    if record.get("step") != _saved_at(blob):
        return (f"{name} evaluated model.pt of step {record.get('step')}, it is now of "
                f"{_saved_at(blob)}")  # fmt: skip
    weights = blob.get("weights") if isinstance(blob, dict) else None
    weights = weights if isinstance(weights, dict) else {}
    try:
        for policy, digest in (record.get("sha256") or {}).items():
            if policy in weights and weights_digest(weights[policy]) != digest:
                return f"{name} evaluated other {policy!r} weights than model.pt holds now"
    except (AttributeError, TypeError, RuntimeError):  # not a dict of tensors
        return f"{name}: model.pt unreadable"
    return None
