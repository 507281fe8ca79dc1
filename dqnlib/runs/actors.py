"""The envs a training run steps: their episode seeds, the episode each is playing, and which
of them wait for a checkpoint; and the process state a checkpoint keeps (RNGs, versions)."""

from __future__ import annotations

import platform
import random
from dataclasses import dataclass, field
from typing import Any

import torch

TRAIN_SEED_STRIDE = 100_000
"""Training episode e of seed s resets with seed s * TRAIN_SEED_STRIDE + e (evaluation seeds start
at 10**9, so the two never meet)."""


def episode_seed(seed: int, episode: int) -> int:
    """The reset seed of training episode ``episode``: reproducible and resumable."""
    return seed * TRAIN_SEED_STRIDE + episode


def rng_states() -> dict[str, Any]:
    """Python's and torch's global RNG states (CUDA's too, where present)."""
    states = {"python": random.getstate(), "torch": torch.get_rng_state()}
    if torch.cuda.is_available():
        states["cuda"] = torch.cuda.get_rng_state_all()
    return states


def set_rng_states(states: dict[str, Any]) -> None:
    v, internal, gauss = states["python"]
    random.setstate((v, tuple(internal), gauss))
    torch.set_rng_state(states["torch"])
    if "cuda" in states and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(states["cuda"])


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


@dataclass
class Episode:
    """The episode one env is playing: its return, length, the losses of the updates made
    while it ran, its early-stop code, and whether it is under way (not at its end)."""

    ret: float = 0.0
    length: int = 0
    losses: list[float] = field(default_factory=list)
    early: int = 0
    under_way: bool = False


class EnvSlots:
    """The ``n`` envs of a run: the episode each plays, how many each has finished (its seed
    stream), and the checkpoint barrier.

    Env k's j-th episode resets with ``episode_seed(seed, j * n + k)``: every env has its own
    stream, the streams never meet, and with one env it is the run's episode count, as it
    always was. A checkpoint is taken only when every env is at an episode end: once one is
    due, an env that ends its episode waits (is not stepped) until all have, then all start
    anew. Which envs wait follows from the step count alone, so a resumed run, which starts
    all its envs afresh at the checkpoint, steps exactly as the run it continues.

    >>> s = EnvSlots(2)
    >>> s.played = [3, 1]
    >>> s.seed_index(0), s.seed_index(1)
    (6, 3)
    """

    def __init__(self, n: int) -> None:
        self.n = int(n)
        self.playing = [Episode() for _ in range(self.n)]
        self.played = [0] * self.n  # episodes each env has finished
        self.waiting: list[int] = []  # ended, waiting for the others and the checkpoint
        self.to_start: list[int] = []  # to reset before the next step

    def seed_index(self, k: int) -> int:
        return self.played[k] * self.n + k

    def stepping(self, steps_left: int) -> list[int]:
        """The envs to step now: those not waiting, at most ``steps_left`` (the budget)."""
        return [k for k in range(self.n) if k not in self.waiting][: max(steps_left, 0)]

    def starts(self) -> list[int]:
        """The envs to reset now (and forget them)."""
        out, self.to_start = self.to_start, []
        return out

    def under_way(self) -> bool:
        return any(p.under_way for p in self.playing)
