"""Experience replay buffers for DQN.

Two buffers share one interface (``add`` / ``sample`` / ``len`` / ``state_dict`` /
``load_state_dict`` / ``nbytes``):

* :class:`ReplayBuffer` stores vector observations (CartPole, the robot env) as-is.
* :class:`FrameReplayBuffer` stores stacked image observations (as produced by
  ``gymnasium.wrappers.FrameStackObservation``) one frame at a time and rebuilds the
  stacks at sample time, so an ``(4, 84, 84)`` observation costs about one ``84 x 84``
  frame instead of eight.

Both are preallocated numpy ring buffers (``pos`` = next slot to write, ``full`` = the
ring has wrapped). ``sample`` draws uniformly with replacement from the sampleable
transitions, builds the batch with numpy fancy indexing and moves every field to the
buffer's device with one ``torch.as_tensor(...).to(device, non_blocking=True)``.

Only true termination stops bootstrapping: the buffers store ``terminated`` and keep
``truncated`` separately (a time-limit truncation is still bootstrapped). ``Batch``
therefore carries ``terminated``, never ``done``.

:class:`PrioritizedReplay` (an extra beyond the brief) wraps either buffer and samples in
proportion to TD-error priorities (Schaul et al., 2016, proportional variant) through a
:class:`SumTree`; its batches carry importance-sampling ``weights`` and the slots drawn.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch

__all__ = ["Batch", "ReplayBuffer", "FrameReplayBuffer", "SumTree", "PrioritizedReplay"]


class Batch(NamedTuple):
    """A batch of transitions, every field a tensor on the buffer's device.

    Attributes:
        obs: ``(B, *obs_shape)``, dtype as stored (``uint8`` images stay ``uint8``;
            the network does the scaling).
        actions: ``(B,)`` int64.
        rewards: ``(B,)`` float32.
        next_obs: ``(B, *obs_shape)``, same dtype as ``obs``.
        terminated: ``(B,)`` float32, ``1.0`` = terminal (do not bootstrap).
        discount: ``(B,)`` float32 ``gamma**m`` of each n-step transition (``rewards`` is
            then its m-step return and ``next_obs`` the state m steps on), or None for
            one-step transitions (the agent's gamma).
        weights: ``(B,)`` float32 importance-sampling weights of a prioritized batch (the
            agent weights each sample's loss by them), or None for a uniform one.
        indices: the slots drawn (numpy int64, ``(B,)``) of a prioritized batch, to give
            their new priorities back (``PrioritizedReplay.update_priorities``), or None.
    """

    obs: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    next_obs: torch.Tensor
    terminated: torch.Tensor
    discount: torch.Tensor | None = None
    weights: torch.Tensor | None = None
    indices: np.ndarray | None = None


def _check_capacity(capacity: int) -> int:
    if isinstance(capacity, bool) or int(capacity) != capacity or capacity < 1:
        raise ValueError(f"capacity must be an integer >= 1, got {capacity!r}")
    return int(capacity)


def _check_shape(shape: tuple[int, ...], name: str) -> tuple[int, ...]:
    shape = tuple(int(s) for s in shape)
    if any(s < 1 for s in shape):
        raise ValueError(f"{name} must contain only positive sizes, got {shape!r}")
    return shape


def _check_batch_size(batch_size: int, available: int) -> None:
    if int(batch_size) != batch_size or batch_size < 1:
        raise ValueError(f"batch_size must be an integer >= 1, got {batch_size!r}")
    if available == 0:
        raise ValueError(f"cannot sample {batch_size} transitions: the buffer is empty")
    if batch_size > available:
        raise ValueError(
            f"cannot sample {batch_size} transitions: the buffer holds only "
            f"{available} sampleable transitions"
        )


class _Base:
    """Shared device / rng / batch-building helpers (not part of the public API)."""

    device: torch.device
    rng: np.random.Generator

    def _init_common(
        self, device: str | torch.device, seed: int | None, n_step: int = 1, gamma: float = 0.99
    ) -> None:
        self.device = torch.device(device)
        self.rng = np.random.default_rng(seed)
        if isinstance(n_step, bool) or int(n_step) != n_step or n_step < 1:
            raise ValueError(f"n_step must be an integer >= 1, got {n_step!r}")
        if not 0.0 <= float(gamma) <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {gamma!r}")
        self.n_step = int(n_step)
        self.gamma = float(gamma)

    def _n_step_window(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For the transitions at slots ``idx``: their m-step returns, ``gamma**m`` and the
        slot of each window's last transition. A window takes up to ``n_step`` transitions
        of one episode in time order and stops after one that is terminated or truncated, or
        at the newest stored transition (the next slot in the ring is ``pos``)."""
        ret = np.zeros(len(idx), dtype=np.float64)
        disc = np.ones(len(idx), dtype=np.float64)
        last = idx.copy()
        j = idx.copy()
        alive = np.ones(len(idx), dtype=bool)
        for _ in range(self.n_step):
            ret[alive] += disc[alive] * self.rewards[j[alive]]
            disc[alive] *= self.gamma
            last[alive] = j[alive]
            nxt = (j + 1) % self.capacity
            alive &= (self.terminated[j] == 0) & ~self.truncated[j] & (nxt != self.pos)
            j = np.where(alive, nxt, j)
        return ret.astype(np.float32), disc.astype(np.float32), last

    def _to(self, array: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(array).to(self.device, non_blocking=True)

    def _arrays(self) -> dict[str, np.ndarray]:  # pragma: no cover - overridden
        raise NotImplementedError

    @property
    def nbytes(self) -> int:
        """Total bytes of the preallocated numpy arrays."""
        return int(sum(a.nbytes for a in self._arrays().values()))

    def _load_arrays(self, d: dict[str, Any]) -> None:
        arrays = self._arrays()
        for name, arr in arrays.items():
            src = np.asarray(d[name])
            if src.shape != arr.shape or src.dtype != arr.dtype:
                raise ValueError(
                    f"state_dict field {name!r} has shape {src.shape} dtype {src.dtype}, "
                    f"expected shape {arr.shape} dtype {arr.dtype}"
                )
        for name, arr in arrays.items():
            arr[...] = d[name]
        self.rng.bit_generator.state = d["rng_state"]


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


class FrameReplayBuffer(_Base):
    """Replay buffer for stacked frames that stores every frame once.

    ``add`` takes the full stacked ``obs`` / ``next_obs`` produced by
    ``gymnasium.wrappers.FrameStackObservation(env, stack)`` (shape
    ``(stack, *frame_shape)``, uint8) but stores only their newest frames: the newest frame
    of each ``next_obs`` and, at an episode start, the newest (reset) frame of ``obs``.
    ``sample`` rebuilds both stacks from the frame ring and never crosses an episode
    boundary: frames before the episode's first frame are clamped to that first frame,
    which is exactly FrameStackObservation's default ``padding_type="reset"``
    (``[f0, f0, f0, f0]``, then ``[f0, f0, f0, f1]``, ...).

    **Memory.** The frame ring holds ``n_frames = capacity + stack + 1 + capacity // 20``
    frames, so frame storage is ``n_frames * prod(frame_shape)`` bytes, which is at most
    ``1.1 * capacity * prod(frame_shape)`` whenever ``capacity >= 20 * (stack + 1)``
    (e.g. ``capacity >= 100`` for ``stack=4``). Per transition there are 33 more bytes
    (two int64 frame indices, int64 action, float32 reward, float32 terminated, bool
    truncated). The ``capacity // 20`` slack frames absorb the extra reset frame of each
    episode start: as long as episodes in the ring average at least ~20 steps, all
    ``capacity`` most recent transitions stay sampleable. With shorter episodes the frame
    ring wraps before the transition ring, and a transition whose stacks need a frame that
    has been overwritten is no longer sampleable. The sampleable transitions are always
    the most recent ``len(self)`` ones.

    **Episode boundaries and checks.** An episode starts at the first ``add`` and at every
    ``add`` after a transition with ``terminated`` or ``truncated`` True, so the caller
    must pass ``truncated=True`` whenever it resets the env for any other reason than
    termination. At an episode start ``obs`` must have reset padding (all ``stack`` frames
    equal), otherwise ``ValueError`` (e.g. ``padding_type="zero"``). Within an episode,
    ``obs[-1]`` must equal the previous ``next_obs[-1]`` (chaining), otherwise
    ``ValueError``; and ``next_obs[-2]`` must equal ``obs[-1]``. These checks compare the
    newest frames only; the older frames of the given stacks are not inspected.

    ``len(self)`` is the number of sampleable transitions.

    Args:
        capacity: Maximum number of transitions kept, >= 1.
        frame_shape: Shape of one frame, e.g. ``(84, 84)``.
        stack: Number of stacked frames, >= 1.
        device: Torch device (str or ``torch.device``) that ``sample`` returns tensors on.
        seed: Seed of the sampling rng (``numpy.random.default_rng``).
        n_step: > 1: batches hold n-step transitions (``Batch.discount``; ``next_obs`` is
            rebuilt from the window's last transition); 1: one-step.
        gamma: The discount of the n-step returns (used only when ``n_step > 1``).
        channels_first: store each ``(H, W, C)`` frame (an RGB stack's) as ``(C, H, W)``, so
            that batches are ``(B, stack, C, H, W)``: a conv net folds that to
            ``(B, stack * C, H, W)`` without a copy, where the env's ``(H, W, C)`` layout
            costs a transposing copy in every forward pass. ``add`` still takes the env's
            ``(stack, H, W, C)`` stacks; the values are the same, only their order changes.

    Example:
        >>> buf = FrameReplayBuffer(capacity=100, frame_shape=(1, 1), stack=3, seed=0)
        >>> f = lambda v: np.full((1, 1), v, dtype=np.uint8)
        >>> obs = np.stack([f(0)] * 3)  # reset: [f0, f0, f0]
        >>> for t in range(1, 4):
        ...     next_obs = np.concatenate([obs[1:], f(t)[None]])
        ...     buf.add(obs, 0, 1.0, next_obs, terminated=t == 3, truncated=False)
        ...     obs = next_obs
        >>> len(buf), buf.n_frames
        (3, 109)
        >>> b = buf.batch_at(buf.valid_indices())
        >>> b.obs.flatten(1).tolist()
        [[0, 0, 0], [0, 0, 1], [0, 1, 2]]
        >>> b.next_obs.flatten(1).tolist()
        [[0, 0, 1], [0, 1, 2], [1, 2, 3]]
        >>> b.terminated.tolist()
        [0.0, 0.0, 1.0]
    """

    def __init__(
        self,
        capacity: int,
        frame_shape: tuple[int, ...],
        stack: int,
        device: str | torch.device = "cpu",
        seed: int | None = None,
        n_step: int = 1,
        gamma: float = 0.99,
        channels_first: bool = False,
    ) -> None:
        self.capacity = _check_capacity(capacity)
        self.frame_shape = _check_shape(frame_shape, "frame_shape")
        if isinstance(stack, bool) or int(stack) != stack or stack < 1:
            raise ValueError(f"stack must be an integer >= 1, got {stack!r}")
        self.stack = int(stack)
        self.obs_shape = (self.stack, *self.frame_shape)
        self.channels_first = bool(channels_first)
        if self.channels_first and len(self.frame_shape) != 3:
            raise ValueError(
                f"channels_first needs (H, W, C) frames, got frame_shape {self.frame_shape}"
            )
        h_w_c = self.frame_shape
        self.stored_shape = (h_w_c[2], h_w_c[0], h_w_c[1]) if self.channels_first else h_w_c
        """One frame as stored, and as batches hold it after the stack axis."""
        self._init_common(device, seed, n_step, gamma)
        n = self.capacity
        self.n_frames = n + self.stack + 1 + n // 20
        self.frames = np.zeros((self.n_frames, *self.stored_shape), dtype=np.uint8)
        # Absolute (never wrapping) frame numbers; frame a lives at frames[a % n_frames].
        self.next_frame = np.zeros(n, dtype=np.int64)  # newest frame of next_obs
        self.episode_start = np.zeros(n, dtype=np.int64)  # first frame of the episode
        self.actions = np.zeros(n, dtype=np.int64)
        self.rewards = np.zeros(n, dtype=np.float32)
        self.terminated = np.zeros(n, dtype=np.float32)
        self.truncated = np.zeros(n, dtype=np.bool_)
        self.pos = 0
        self.full = False
        self.num_added = 0  # transitions ever added
        self.frames_written = 0  # frames ever written
        self.oldest = 0  # absolute number of the oldest sampleable transition
        self._new_episode = True
        self._cur_episode_start = 0
        # Frame offsets of the (stack + 1) frames spanned by obs and next_obs.
        self._offsets = np.arange(-self.stack, 1, dtype=np.int64)

    def _arrays(self) -> dict[str, np.ndarray]:
        return {
            "frames": self.frames,
            "next_frame": self.next_frame,
            "episode_start": self.episode_start,
            "actions": self.actions,
            "rewards": self.rewards,
            "terminated": self.terminated,
            "truncated": self.truncated,
        }

    def __len__(self) -> int:
        return self.num_added - self.oldest

    def _as_stored(self, frame: np.ndarray) -> np.ndarray:
        """A frame in the env's layout as the ring stores it (a view)."""
        return frame.transpose(2, 0, 1) if self.channels_first else frame

    def _write_frame(self, frame: np.ndarray) -> int:
        a = self.frames_written
        self.frames[a % self.n_frames] = self._as_stored(frame)
        self.frames_written = a + 1
        return a

    def add(
        self,
        obs: Any,
        action: int,
        reward: float,
        next_obs: Any,
        terminated: bool,
        truncated: bool,
    ) -> None:
        """Store one transition given the full stacked observations.

        Args:
            obs: Stacked observation before the action, shape ``(stack, *frame_shape)``,
                uint8, as produced by ``FrameStackObservation``.
            action: Discrete action index.
            reward: Reward received.
            next_obs: Stacked observation after the action (the real final observation
                when the episode ended).
            terminated: True if the episode truly ended (no bootstrapping).
            truncated: True if the episode was cut off; the next ``add`` starts a new
                episode but this transition is still bootstrapped.

        Raises:
            ValueError: On wrong shape/dtype, an episode-start ``obs`` without reset
                padding, or ``obs`` not chained to the previous ``next_obs``.
        """
        obs = np.asarray(obs)
        next_obs = np.asarray(next_obs)
        for name, o in (("obs", obs), ("next_obs", next_obs)):
            if o.shape != self.obs_shape:
                raise ValueError(f"{name} has shape {o.shape}, expected {self.obs_shape}")
            if o.dtype != np.uint8:
                raise ValueError(f"{name} has dtype {o.dtype}, expected uint8")
        if self.stack > 1 and not np.array_equal(next_obs[-2], obs[-1]):
            raise ValueError("next_obs[-2] differs from obs[-1]: next_obs is not obs shifted")

        if self._new_episode:
            if not (obs == obs[-1]).all():
                raise ValueError(
                    "episode-start obs is not padded by repeating its first frame; use "
                    "FrameStackObservation(env, stack) with the default padding_type='reset'"
                )
            self._cur_episode_start = self._write_frame(obs[-1])
        else:
            prev = (self.frames_written - 1) % self.n_frames
            if not np.array_equal(self._as_stored(obs[-1]), self.frames[prev]):
                raise ValueError(
                    "obs[-1] differs from the previous next_obs[-1]: consecutive adds of one "
                    "episode must be chained; pass terminated=True or truncated=True before "
                    "resetting the environment"
                )
        nxt = self._write_frame(next_obs[-1])

        i = self.pos
        self.next_frame[i] = nxt
        self.episode_start[i] = self._cur_episode_start
        self.actions[i] = action
        self.rewards[i] = reward
        self.terminated[i] = float(bool(terminated))
        self.truncated[i] = bool(truncated)
        self.pos = (i + 1) % self.capacity
        self.full = self.full or self.pos == 0
        self.num_added += 1
        self._new_episode = bool(terminated) or bool(truncated)

        # Drop transitions that were overwritten in the transition ring or whose frames
        # were overwritten in the frame ring. Their oldest needed frame is non-decreasing
        # in add order, so the sampleable set is always a suffix: advance a pointer.
        self.oldest = max(self.oldest, self.num_added - self.capacity)
        first_kept = self.frames_written - self.n_frames
        while self.oldest < self.num_added:
            j = self.oldest % self.capacity
            need = max(int(self.next_frame[j]) - self.stack, int(self.episode_start[j]))
            if need >= first_kept:
                break
            self.oldest += 1

    def valid_indices(self) -> np.ndarray:
        """Slots of the sampleable transitions, oldest first.

        Example:
            >>> buf = FrameReplayBuffer(2, (1,), stack=1)
            >>> z = np.zeros((1, 1), dtype=np.uint8)
            >>> for t in range(3):
            ...     buf.add(z, 0, 0.0, z, False, False)
            >>> buf.valid_indices().tolist()
            [1, 0]
        """
        return np.arange(self.oldest, self.num_added) % self.capacity

    def batch_at(self, indices: Any) -> Batch:
        """Build the batch of the transitions at the given slots, rebuilding the stacks.

        Args:
            indices: Integer array of slots; they must be sampleable (see
                :meth:`valid_indices`), this is not checked.

        Returns:
            The transitions as a :class:`Batch`; ``obs``/``next_obs`` are
            ``(B, stack, *stored_shape)`` uint8 (``frame_shape`` unless ``channels_first``).
        """
        idx = np.asarray(indices, dtype=np.int64)
        if self.n_step > 1:
            return self._n_step_batch(idx)
        frame_nums = np.maximum(
            self.next_frame[idx, None] + self._offsets, self.episode_start[idx, None]
        )
        rows = frame_nums % self.n_frames
        # One gather into one (2, B, stack, *frame_shape) block: obs and next_obs are its
        # two contiguous halves. A single large allocation is several times faster than
        # two live ones (the allocator otherwise returns pages to the OS each call).
        block = self.frames[np.stack((rows[:, :-1], rows[:, 1:]))]
        return Batch(
            obs=self._to(block[0]),
            actions=self._to(self.actions[idx]),
            rewards=self._to(self.rewards[idx]),
            next_obs=self._to(block[1]),
            terminated=self._to(self.terminated[idx]),
        )

    def _n_step_batch(self, idx: np.ndarray) -> Batch:
        """The n-step batch: ``obs`` of each slot's transition, ``next_obs`` of its window's
        last one (same episode, so the same clamping to its first frame)."""
        ret, disc, last = self._n_step_window(idx)
        first = np.maximum(self.next_frame[idx, None] + self._offsets[:-1],
                           self.episode_start[idx, None])  # fmt: skip
        after = np.maximum(self.next_frame[last, None] + self._offsets[1:],
                           self.episode_start[last, None])  # fmt: skip
        block = self.frames[np.stack((first, after)) % self.n_frames]
        return Batch(
            obs=self._to(block[0]),
            actions=self._to(self.actions[idx]),
            rewards=self._to(ret),
            next_obs=self._to(block[1]),
            terminated=self._to(self.terminated[last]),
            discount=self._to(disc),
        )

    def sample(self, batch_size: int) -> Batch:
        """Sample ``batch_size`` sampleable transitions uniformly with replacement.

        Args:
            batch_size: Number of transitions, at most ``len(self)``.

        Returns:
            A :class:`Batch` of tensors on the buffer's device.

        Raises:
            ValueError: If fewer than ``batch_size`` transitions are sampleable.
        """
        _check_batch_size(batch_size, len(self))
        t = self.rng.integers(self.oldest, self.num_added, size=int(batch_size))
        return self.batch_at(t % self.capacity)

    def state_dict(self, copy: bool = True) -> dict[str, Any]:
        """Return arrays (copies; ``copy=False``: the buffer's own, to write out at once), ring
        counters and the rng state.

        Example:
            >>> a = FrameReplayBuffer(4, (1,), stack=2, seed=3)
            >>> a.add(np.zeros((2, 1), np.uint8), 1, 0.5, np.array([[0], [7]], np.uint8),
            ...       False, True)
            >>> b = FrameReplayBuffer(4, (1,), stack=2)
            >>> b.load_state_dict(a.state_dict())
            >>> b.sample(1).next_obs.flatten().tolist()
            [0, 7]
        """
        d: dict[str, Any] = {k: v.copy() if copy else v for k, v in self._arrays().items()}
        d.update(
            pos=self.pos,
            full=self.full,
            num_added=self.num_added,
            frames_written=self.frames_written,
            oldest=self.oldest,
            new_episode=self._new_episode,
            cur_episode_start=self._cur_episode_start,
            rng_state=self.rng.bit_generator.state,
        )
        return d

    def load_state_dict(self, d: dict[str, Any]) -> None:
        """Restore the state returned by :meth:`state_dict`.

        Raises:
            ValueError: If array shapes or dtypes do not match this buffer.
        """
        self._load_arrays(d)
        self.pos = int(d["pos"])
        self.full = bool(d["full"])
        self.num_added = int(d["num_added"])
        self.frames_written = int(d["frames_written"])
        self.oldest = int(d["oldest"])
        self._new_episode = bool(d["new_episode"])
        self._cur_episode_start = int(d["cur_episode_start"])


class SumTree:
    """Non-negative values on ``size`` leaves and their sums in a binary tree (one array), for
    drawing a leaf with probability proportional to its value in O(log size).

    Each parent is recomputed from its two children on every change (no running deltas), so
    the sums carry no drift however long a run.

    Example:
        >>> t = SumTree(3)
        >>> t.set([0, 1, 2], [1.0, 3.0, 0.0])
        >>> t.total, t.find(np.array([0.5, 1.0, 3.9])).tolist()
        (4.0, [0, 1, 1])
    """

    def __init__(self, size: int) -> None:
        self.size = _check_capacity(size)
        self.leaves_at = max(2, 1 << (self.size - 1).bit_length())  # first leaf's position
        self.tree = np.zeros(2 * self.leaves_at, dtype=np.float64)

    @property
    def total(self) -> float:
        """The sum of all leaves."""
        return float(self.tree[1])

    def values(self, idx: Any = None) -> np.ndarray:
        """The leaves' values (all ``size`` of them, or those at ``idx``); a view for all."""
        leaves = self.tree[self.leaves_at : self.leaves_at + self.size]
        return leaves if idx is None else leaves[np.asarray(idx, dtype=np.int64)]

    def set(self, idx: Any, values: Any) -> None:
        """Set the leaves at ``idx`` to ``values`` (>= 0) and update their ancestors."""
        idx = np.asarray(idx, dtype=np.int64).reshape(-1)
        if idx.size == 0:
            return
        if idx.min() < 0 or idx.max() >= self.size:
            raise IndexError(f"leaf index out of range [0, {self.size}): {idx.tolist()}")
        values = np.broadcast_to(np.asarray(values, dtype=np.float64), idx.shape)
        if not (np.isfinite(values).all() and (values >= 0).all()):
            raise ValueError(f"SumTree values must be finite and >= 0, got {values.tolist()}")
        node = idx + self.leaves_at
        self.tree[node] = values
        while True:  # every node of a level at once, up to the root
            node = np.unique(node // 2)
            self.tree[node] = self.tree[2 * node] + self.tree[2 * node + 1]
            if node[0] == 1:
                break

    def find(self, targets: np.ndarray) -> np.ndarray:
        """For each target in [0, total): the leaf whose span of the running sum holds it.
        A subtree of sum 0 is never entered (rounding cannot pick a zero leaf)."""
        node = np.ones(len(targets), dtype=np.int64)
        v = np.asarray(targets, dtype=np.float64).copy()
        while node[0] < self.leaves_at:
            left = 2 * node
            lsum = self.tree[left]
            right = (v >= lsum) & (self.tree[left + 1] > 0)
            v = np.where(right, v - lsum, v)
            node = np.where(right, left + 1, left)
        return node - self.leaves_at


class PrioritizedReplay:
    """Proportional prioritized replay (Schaul et al., 2016) around a uniform buffer.

    An extra beyond the brief (``DQNConfig.per_alpha > 0``). Transition ``i`` is drawn with
    probability ``P(i) = p_i / sum_k p_k``, its priority ``p_i = (|delta_i| + eps) ** alpha``
    from its last TD error ``delta_i``; a new transition gets the largest priority given so
    far (1 at first), so it is replayed soon. A batch is drawn stratified (one draw in each
    of ``B`` equal spans of the running sum) and carries the importance-sampling weights
    ``w_i = (N P(i)) ** -beta / max_j w_j`` over the batch's ``j`` (as Dopamine does), which
    undo the bias of the non-uniform draw at ``beta = 1``. ``beta`` goes linearly from
    ``beta`` to 1 over ``beta_steps`` agent steps (``set_step``; 0: ``beta`` throughout).

    Storage, ``len``, n-step batches and everything else are the wrapped buffer's; a
    transition that the buffer can no longer sample (overwritten, or a frame buffer's
    evicted frames) has priority 0. The sampling rng is the buffer's, so ``state_dict``
    (the buffer's plus the priorities) restores a run exactly.

    Example:
        >>> buf = PrioritizedReplay(ReplayBuffer(4, (1,), seed=0), alpha=1.0)
        >>> for t in range(3):
        ...     buf.add([t], 0, 0.0, [t], False, False)
        >>> buf.update_priorities(np.array([0, 1, 2]), np.array([0.0, 0.0, 3.0]))
        >>> b = buf.sample(2)
        >>> b.indices.tolist(), b.obs.flatten().tolist()
        ([2, 2], [2.0, 2.0])
    """

    def __init__(
        self,
        buffer: ReplayBuffer | FrameReplayBuffer,
        alpha: float = 0.6,
        beta: float = 0.4,
        beta_steps: int = 0,
        eps: float = 1e-6,
    ) -> None:
        for name, v in (("alpha", alpha), ("beta", beta)):
            if not 0.0 <= float(v) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {v!r}")
        if isinstance(beta_steps, bool) or int(beta_steps) != beta_steps or beta_steps < 0:
            raise ValueError(f"beta_steps must be an integer >= 0, got {beta_steps!r}")
        if not float(eps) > 0:
            raise ValueError(f"eps must be > 0, got {eps!r}")
        self.buffer = buffer
        self.alpha, self.beta0, self.beta_steps = float(alpha), float(beta), int(beta_steps)
        self.beta = self.beta0
        self.eps = float(eps)
        self.tree = SumTree(buffer.capacity)
        self.max_priority = 1.0

    def __getattr__(self, name: str) -> Any:  # capacity, pos, num_added, ... of the buffer
        if name == "buffer":
            raise AttributeError(name)
        return getattr(self.buffer, name)

    def __len__(self) -> int:
        return len(self.buffer)

    @property
    def nbytes(self) -> int:
        """The wrapped buffer's arrays plus the sum tree."""
        return self.buffer.nbytes + int(self.tree.tree.nbytes)

    def set_step(self, step: int) -> None:
        """``beta`` at agent step ``step``: linear from its start to 1 over ``beta_steps``."""
        if self.beta_steps <= 0:
            self.beta = self.beta0
        else:
            self.beta = self.beta0 + (1.0 - self.beta0) * min(1.0, step / self.beta_steps)

    def add(self, obs: Any, action: int, reward: float, next_obs: Any, terminated: bool,
            truncated: bool) -> None:  # fmt: skip
        """The buffer's ``add``; the new transition gets the largest priority so far, and the
        transitions the buffer can no longer sample get 0."""
        b = self.buffer
        slot = b.pos
        before = getattr(b, "oldest", None)
        b.add(obs, action, reward, next_obs, terminated, truncated)
        if before is not None and b.oldest > before:  # a frame buffer evicted these
            gone = np.arange(before, b.oldest) % b.capacity
            self.tree.set(gone, 0.0)
        self.tree.set([slot], self.max_priority)

    def sample(self, batch_size: int) -> Batch:
        """A stratified proportional draw of ``batch_size`` transitions, with their weights
        (``Batch.weights``, at the current ``beta``) and slots (``Batch.indices``)."""
        _check_batch_size(batch_size, len(self))
        n = int(batch_size)
        total = self.tree.total
        u = (np.arange(n) + self.buffer.rng.random(n)) * (total / n)
        idx = self.tree.find(np.minimum(u, np.nextafter(total, 0.0)))
        prob = self.tree.values(idx) / total
        w = (len(self) * prob) ** -self.beta
        w = (w / w.max()).astype(np.float32)
        batch = self.buffer.batch_at(idx)
        return batch._replace(weights=self.buffer._to(w), indices=idx)

    def update_priorities(self, indices: np.ndarray, td_errors: Any) -> None:
        """New priorities ``(|td_error| + eps) ** alpha`` for the transitions at ``indices``."""
        err = np.abs(np.asarray(td_errors, dtype=np.float64)).reshape(-1)
        if not np.isfinite(err).all():
            raise ValueError("TD errors must be finite to become priorities")
        p = (err + self.eps) ** self.alpha
        self.tree.set(indices, p)
        self.max_priority = max(self.max_priority, float(p.max()))

    def state_dict(self, copy: bool = True) -> dict[str, Any]:
        """The buffer's state plus the priorities (``per_priorities``) and the largest one."""
        d = self.buffer.state_dict(copy=copy)
        pr = self.tree.values()
        d.update(per_priorities=pr.copy() if copy else pr, per_max_priority=self.max_priority)
        return d

    def load_state_dict(self, d: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s state.

        Raises:
            ValueError: If it holds no priorities (a uniform buffer's state) or they do not
                fit this buffer.
        """
        if "per_priorities" not in d:
            raise ValueError(
                "state_dict has no field 'per_priorities': it is a uniform replay's state, "
                "not a prioritized one's"
            )
        pr = np.asarray(d["per_priorities"], dtype=np.float64)
        if pr.shape != (self.tree.size,):
            raise ValueError(
                f"state_dict field 'per_priorities' has shape {pr.shape}, expected "
                f"({self.tree.size},)"
            )
        self.buffer.load_state_dict(d)
        self.tree.set(np.arange(self.tree.size), pr)
        self.max_priority = float(d["per_max_priority"])
