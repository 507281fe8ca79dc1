"""What every replay buffer shares: the :class:`Batch` it samples, the :class:`Replay`
protocol it implements, the argument checks and the uniform buffers' common base."""

from __future__ import annotations

import os
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np
import torch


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


@runtime_checkable
class Replay(Protocol):
    """What the training loop (``dqnlib.train``) and ``TrainingRun`` use of a replay buffer;
    :class:`ReplayBuffer`, :class:`FrameReplayBuffer` and :class:`PrioritizedReplay` all
    implement it.

    The ring has ``capacity`` slots, ``pos`` is the next one to write and ``full`` says the
    ring has wrapped. The sampleable transitions are always the ``len(self)`` most recent
    ones, in the slots just before ``pos``.
    """

    @property
    def capacity(self) -> int: ...

    @property
    def pos(self) -> int: ...

    @property
    def full(self) -> bool: ...

    @property
    def nbytes(self) -> int: ...

    def __len__(self) -> int: ...

    def add(self, obs: Any, action: int, reward: float, next_obs: Any, terminated: bool,
            truncated: bool) -> None: ...  # fmt: skip

    def sample(self, batch_size: int) -> Batch: ...

    def set_step(self, step: int) -> None:
        """Bring step-dependent settings (prioritized replay's beta) to agent step ``step``."""
        ...

    def after_update(self, batch: Batch, td_errors: torch.Tensor | None) -> None:
        """Take the TD errors of an update on ``batch`` (prioritized replay: new priorities)."""
        ...

    def state_dict(self, copy: bool = True) -> dict[str, Any]: ...

    def load_state_dict(self, d: dict[str, Any]) -> None: ...


def physical_memory() -> int | None:
    """This machine's physical memory in bytes (None where the system does not say)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, OSError, ValueError):  # pragma: no cover - not on Linux/macOS
        return None


def format_bytes(n: float) -> str:
    """``n`` bytes in the largest binary unit that keeps it >= 1.

    >>> format_bytes(1.6e12), format_bytes(3 << 30), format_bytes(512)
    ('1.46 TiB', '3.00 GiB', '512 B')
    """
    for unit in ("TiB", "GiB", "MiB", "KiB"):
        size = 1 << {"TiB": 40, "GiB": 30, "MiB": 20, "KiB": 10}[unit]
        if n >= size:
            return f"{n / size:.2f} {unit}"
    return f"{int(n)} B"


def check_memory(nbytes: int, what: str, fix: str = "") -> None:
    """Refuse to allocate ``nbytes`` for ``what`` where it is more than this machine's
    physical memory: a clear error naming the size, not numpy's MemoryError (or a machine
    swapping to a halt) half-way into the allocation.

    Raises:
        ValueError: ``what``, both sizes and ``fix`` (what to do) in the message.
    """
    mem = physical_memory()
    if mem is not None and nbytes > mem:
        raise ValueError(
            f"{what} needs {format_bytes(nbytes)} of memory, more than this machine's "
            f"{format_bytes(mem)}" + (f": {fix}" if fix else "")
        )


def check_buffer_memory(capacity: int, nbytes: int) -> None:
    """:func:`check_memory` for a buffer of ``capacity`` transitions, naming the setting."""
    check_memory(nbytes, f"a replay buffer of buffer_size={capacity:,} transitions",
                 "lower buffer_size")  # fmt: skip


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

    def set_step(self, step: int) -> None:
        """Nothing to do: a uniform draw has no step-dependent settings."""

    def after_update(self, batch: Batch, td_errors: torch.Tensor | None) -> None:
        """Nothing to do: a uniform draw does not use the TD errors.

        Example:
            >>> from dqnlib.replay import ReplayBuffer
            >>> buf = ReplayBuffer(2, (1,), seed=0)
            >>> buf.add([1.0], 0, 1.0, [2.0], False, False)
            >>> before = buf.state_dict()
            >>> buf.after_update(buf.sample(1), torch.tensor([5.0]))
            >>> buf.state_dict()["rng_state"] == before["rng_state"]
            True
        """
