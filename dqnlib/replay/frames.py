"""The uniform replay buffer for stacked frames, which stores every frame once."""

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
        frame_bytes = int(np.prod(self.stored_shape))
        check_buffer_memory(n, self.n_frames * frame_bytes + n * (8 + 8 + 8 + 4 + 4 + 1))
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
