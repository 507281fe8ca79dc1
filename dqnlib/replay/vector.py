"""The uniform replay buffer for vector observations."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from .base import (
    Batch,
    _Base,
    _check_batch_size,
    _check_capacity,
    _check_shape,
    check_buffer_memory,
)


class ReplayBuffer(_Base):
    """Uniform replay buffer for vector observations.

    Stores ``obs`` and ``next_obs`` explicitly, so memory is
    ``2 * capacity * prod(obs_shape) * itemsize`` plus ``17`` bytes per transition
    (int64 action, float32 reward, float32 terminated, bool truncated).

    ``len(buffer)`` is the number of stored transitions (at most ``capacity``); all of
    them are sampleable.

    Args:
        capacity: Maximum number of transitions kept (oldest overwritten first), >= 1.
        obs_shape: Shape of one observation, e.g. ``(4,)`` for CartPole.
        obs_dtype: numpy dtype used to store observations.
        device: Torch device (str or ``torch.device``) that ``sample`` returns tensors on.
        seed: Seed of the sampling rng (``numpy.random.default_rng``).
        n_step: > 1: batches hold n-step transitions (``Batch.discount``); 1: one-step.
        gamma: The discount of the n-step returns (used only when ``n_step > 1``).

    Example:
        >>> buf = ReplayBuffer(capacity=3, obs_shape=(2,), seed=0)
        >>> for t in range(4):
        ...     buf.add([t, t], t, float(t), [t + 1, t + 1], terminated=t == 3, truncated=False)
        >>> len(buf), buf.pos, buf.full
        (3, 1, True)
        >>> sorted(buf.actions.tolist())  # transition 0 was overwritten
        [1, 2, 3]
        >>> b = buf.sample(2)
        >>> b.obs.shape, b.obs.dtype, b.actions.dtype, b.terminated.dtype
        (torch.Size([2, 2]), torch.float32, torch.int64, torch.float32)
        >>> buf.nbytes == 2 * 3 * 2 * 4 + 3 * (8 + 4 + 4 + 1)
        True
    """

    def __init__(
        self,
        capacity: int,
        obs_shape: tuple[int, ...],
        obs_dtype: Any = np.float32,
        device: str | torch.device = "cpu",
        seed: int | None = None,
        n_step: int = 1,
        gamma: float = 0.99,
    ) -> None:
        self.capacity = _check_capacity(capacity)
        self.obs_shape = _check_shape(obs_shape, "obs_shape")
        self.obs_dtype = np.dtype(obs_dtype)
        self._init_common(device, seed, n_step, gamma)
        n = self.capacity
        obs_bytes = int(np.prod(self.obs_shape)) * self.obs_dtype.itemsize
        check_buffer_memory(n, n * (2 * obs_bytes + 8 + 4 + 4 + 1))  # before allocating
        self.obs = np.zeros((n, *self.obs_shape), dtype=self.obs_dtype)
        self.next_obs = np.zeros((n, *self.obs_shape), dtype=self.obs_dtype)
        self.actions = np.zeros(n, dtype=np.int64)
        self.rewards = np.zeros(n, dtype=np.float32)
        self.terminated = np.zeros(n, dtype=np.float32)
        self.truncated = np.zeros(n, dtype=np.bool_)
        self.pos = 0
        self.full = False

    def _arrays(self) -> dict[str, np.ndarray]:
        return {
            "obs": self.obs,
            "next_obs": self.next_obs,
            "actions": self.actions,
            "rewards": self.rewards,
            "terminated": self.terminated,
            "truncated": self.truncated,
        }

    def __len__(self) -> int:
        return self.capacity if self.full else self.pos

    def add(
        self,
        obs: Any,
        action: int,
        reward: float,
        next_obs: Any,
        terminated: bool,
        truncated: bool,
    ) -> None:
        """Store one transition, overwriting the oldest one when the ring is full.

        Args:
            obs: Observation before the action, shape ``obs_shape``.
            action: Discrete action index.
            reward: Reward received.
            next_obs: Observation after the action (the real final observation when the
                episode ended), shape ``obs_shape``.
            terminated: True if the episode truly ended (no bootstrapping).
            truncated: True if the episode was cut off (e.g. time limit); kept separately
                and does not stop bootstrapping.

        Raises:
            ValueError: If ``obs`` or ``next_obs`` has the wrong shape.
        """
        obs = np.asarray(obs)
        next_obs = np.asarray(next_obs)
        for name, o in (("obs", obs), ("next_obs", next_obs)):
            if o.shape != self.obs_shape:
                raise ValueError(f"{name} has shape {o.shape}, expected {self.obs_shape}")
        i = self.pos
        self.obs[i] = obs
        self.next_obs[i] = next_obs
        self.actions[i] = action
        self.rewards[i] = reward
        self.terminated[i] = float(bool(terminated))
        self.truncated[i] = bool(truncated)
        self.pos = (i + 1) % self.capacity
        self.full = self.full or self.pos == 0

    def valid_indices(self) -> np.ndarray:
        """Slots of the sampleable transitions, oldest first.

        Example:
            >>> buf = ReplayBuffer(2, (1,))
            >>> for t in range(3):
            ...     buf.add([t], 0, 0.0, [t], False, False)
            >>> buf.valid_indices().tolist()
            [1, 0]
        """
        if self.full:
            return (self.pos + np.arange(self.capacity)) % self.capacity
        return np.arange(self.pos)

    def batch_at(self, indices: Any) -> Batch:
        """Build the batch of the transitions stored at the given slots.

        Args:
            indices: Integer array of slots (see :meth:`valid_indices`).

        Returns:
            The transitions as a :class:`Batch` on the buffer's device.
        """
        idx = np.asarray(indices, dtype=np.int64)
        if self.n_step > 1:
            ret, disc, last = self._n_step_window(idx)
            return Batch(
                obs=self._to(self.obs[idx]),
                actions=self._to(self.actions[idx]),
                rewards=self._to(ret),
                next_obs=self._to(self.next_obs[last]),
                terminated=self._to(self.terminated[last]),
                discount=self._to(disc),
            )
        return Batch(
            obs=self._to(self.obs[idx]),
            actions=self._to(self.actions[idx]),
            rewards=self._to(self.rewards[idx]),
            next_obs=self._to(self.next_obs[idx]),
            terminated=self._to(self.terminated[idx]),
        )

    def sample(self, batch_size: int) -> Batch:
        """Sample ``batch_size`` transitions uniformly with replacement.

        Args:
            batch_size: Number of transitions, at most ``len(self)``.

        Returns:
            A :class:`Batch` of tensors on the buffer's device.

        Raises:
            ValueError: If the buffer holds fewer than ``batch_size`` transitions.
        """
        n = len(self)
        _check_batch_size(batch_size, n)
        idx = self.rng.integers(0, n, size=int(batch_size))
        return self.batch_at(idx)

    def state_dict(self, copy: bool = True) -> dict[str, Any]:
        """Return arrays (copies; ``copy=False``: the buffer's own, to write out at once),
        ``pos``/``full`` and the rng state.

        Example:
            >>> a = ReplayBuffer(4, (1,), seed=1)
            >>> a.add([1.0], 1, 1.0, [2.0], False, False)
            >>> b = ReplayBuffer(4, (1,))
            >>> b.load_state_dict(a.state_dict())
            >>> len(b), b.sample(1).obs.tolist()
            (1, [[1.0]])
        """
        d: dict[str, Any] = {k: v.copy() if copy else v for k, v in self._arrays().items()}
        d.update(pos=self.pos, full=self.full, rng_state=self.rng.bit_generator.state)
        return d

    def load_state_dict(self, d: dict[str, Any]) -> None:
        """Restore the state returned by :meth:`state_dict`.

        Raises:
            ValueError: If array shapes or dtypes do not match this buffer.
        """
        self._load_arrays(d)
        self.pos = int(d["pos"])
        self.full = bool(d["full"])
