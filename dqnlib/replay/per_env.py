"""Replay for N envs stepped side by side: one single-env buffer per env, sampled as one."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from .base import Batch, _Base, _check_batch_size


class PerEnvReplay(_Base):
    """One buffer per env (``envs[k]`` takes env k's transitions, in its own order), sampled
    uniformly over the union of their sampleable transitions.

    Why a buffer per env and not one shared ring: a :class:`FrameReplayBuffer` rebuilds each
    stack from consecutive frames of one episode, so two envs' frames must never interleave
    in one ring; a buffer each keeps every env's chaining and episode boundaries exactly as
    a single-env run keeps its own (n-step windows too). Each holds ``capacity / n`` of the
    total, so memory and the replay's reach in env frames are those of one buffer.

    The sub-buffers keep their arrays on the CPU; a batch is gathered from them, put in one
    tensor per field and moved to ``device`` once.

    Args:
        buffers: the per-env buffers (:class:`ReplayBuffer` or :class:`FrameReplayBuffer`,
            all alike, on the CPU).
        device: where batches go.
        seed: the seed of the sampling rng (the sub-buffers' own rngs are not used).

    Example:
        >>> from dqnlib.replay import ReplayBuffer
        >>> r = PerEnvReplay([ReplayBuffer(4, (1,)), ReplayBuffer(4, (1,))], seed=0)
        >>> r.envs[0].add([1.0], 0, 0.0, [2.0], False, False)
        >>> r.envs[1].add([5.0], 1, 1.0, [6.0], True, False)
        >>> len(r), set(r.sample(2).obs.flatten().tolist()) <= {1.0, 5.0}
        (2, True)
    """

    def __init__(self, buffers: Sequence[Any], device: str | torch.device = "cpu",
                 seed: int | None = None) -> None:  # fmt: skip
        if len(buffers) < 2:
            raise ValueError(f"PerEnvReplay takes two buffers or more, got {len(buffers)}")
        self.envs = list(buffers)
        first = self.envs[0]
        self._init_common(device, seed, first.n_step, first.gamma)

    @property
    def capacity(self) -> int:
        return sum(b.capacity for b in self.envs)

    @property
    def num_added(self) -> int:
        """Transitions ever added (all envs)."""
        return sum(getattr(b, "num_added", len(b)) for b in self.envs)

    @property
    def nbytes(self) -> int:
        return sum(b.nbytes for b in self.envs)

    def __len__(self) -> int:
        return sum(len(b) for b in self.envs)

    def add(self, *args: Any, **kwargs: Any) -> None:
        raise TypeError("PerEnvReplay.add: add env k's transitions to replay.envs[k]")

    @staticmethod
    def _slots(buffer: Any, t: np.ndarray) -> np.ndarray:
        """Slots of the ``t``-th sampleable transitions of one buffer (0: its oldest)."""
        if hasattr(buffer, "oldest"):  # a frame buffer: the sampleable set is a suffix
            return (buffer.oldest + t) % buffer.capacity
        return t  # a vector ring: slots 0 .. len - 1 are all sampleable

    def sample(self, batch_size: int) -> Batch:
        """``batch_size`` transitions drawn uniformly (with replacement) from all envs'."""
        sizes = np.array([len(b) for b in self.envs], dtype=np.int64)
        _check_batch_size(batch_size, int(sizes.sum()))
        t = self.rng.integers(0, int(sizes.sum()), size=int(batch_size))
        ends = np.cumsum(sizes)
        which = np.searchsorted(ends, t, side="right")
        parts = []
        for k, b in enumerate(self.envs):
            mine = which == k
            if mine.any():
                local = t[mine] - (ends[k] - sizes[k])
                parts.append(b.batch_at(self._slots(b, local)))
        fields = {}
        for name in Batch._fields:
            got = [getattr(p, name) for p in parts]
            if got[0] is not None:
                fields[name] = torch.cat(got).to(self.device, non_blocking=True)
        return Batch(**fields)

    def state_dict(self, copy: bool = True) -> dict[str, Any]:
        """One flat dict: env k's entries under ``env{k}.``, and the sampling rng's state."""
        d: dict[str, Any] = {"n_envs": len(self.envs), "rng_state": self.rng.bit_generator.state}
        for k, b in enumerate(self.envs):
            d |= {f"env{k}.{key}": v for key, v in b.state_dict(copy=copy).items()}
        return d

    def load_state_dict(self, d: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s state.

        Raises:
            ValueError: a state of another number of envs, or arrays that do not fit.
        """
        if d.get("n_envs") != len(self.envs):
            raise ValueError(f"a replay state of n_envs={d.get('n_envs', 1)}, not {len(self.envs)}")
        for k, b in enumerate(self.envs):
            pre = f"env{k}."
            b.load_state_dict({key[len(pre) :]: v for key, v in d.items() if key.startswith(pre)})
        self.rng.bit_generator.state = d["rng_state"]
