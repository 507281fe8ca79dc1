"""Proportional prioritized replay (an extra beyond the brief): the :class:`SumTree` and the
:class:`PrioritizedReplay` that wraps a uniform buffer."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from .base import Batch, _check_batch_size, _check_capacity
from .frames import FrameReplayBuffer
from .vector import ReplayBuffer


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

    def __getattr__(self, name: str) -> Any:  # num_added, oldest, rng, ... of the buffer
        if name == "buffer":
            raise AttributeError(name)
        return getattr(self.buffer, name)

    @property
    def capacity(self) -> int:
        return self.buffer.capacity

    @property
    def pos(self) -> int:
        return self.buffer.pos

    @property
    def full(self) -> bool:
        return self.buffer.full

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
        slot, before = b.pos, len(b)
        b.add(obs, action, reward, next_obs, terminated, truncated)
        # The sampleable transitions are the len(b) newest ones (Replay): this add dropped the
        # oldest before + 1 - len(b) of them (a full ring's overwritten slot, a frame buffer's
        # evicted frames). The overwritten slot holds the new transition.
        gone = np.arange(slot - before, slot + 1 - len(b)) % b.capacity
        self.tree.set(gone[gone != slot], 0.0)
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

    def after_update(self, batch: Batch, td_errors: torch.Tensor | np.ndarray) -> None:
        """New priorities for the batch's transitions from the update's TD errors
        (``DQNAgent.td_errors``)."""
        if isinstance(td_errors, torch.Tensor):
            td_errors = td_errors.cpu().numpy()
        self.update_priorities(batch.indices, td_errors)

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
