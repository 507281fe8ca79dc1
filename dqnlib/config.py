"""Hyperparameters: one frozen, validated dataclass and the four named method presets.

>>> cfg = preset("double_dueling", lr=3e-4)
>>> cfg.double, cfg.dueling, cfg.lr
(True, True, 0.0003)
>>> DQNConfig(gamma=1.5)
Traceback (most recent call last):
    ...
ValueError: gamma=1.5 is out of range: must be in [0, 1]
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import torch

from .checks import check_bool, check_int, check_real, is_int, is_real
from .networks import build_qnet

LOSSES = ("huber", "mse")

# (out_channels, kernel, stride) per conv layer: the Nature-DQN trunk (Mnih et al., 2015).
NATURE_CONV: tuple[tuple[int, int, int], ...] = ((32, 8, 4), (64, 4, 2), (64, 3, 1))
# A two-layer trunk sized for a CPU learner (Mnih et al., 2013's NIPS net): ~2.5x cheaper.
SMALL_CONV: tuple[tuple[int, int, int], ...] = ((16, 8, 4), (32, 4, 2))


@dataclass(frozen=True)
class DQNConfig:
    """Every hyperparameter of a DQN-family agent. Frozen, so a run's config cannot drift."""

    gamma: float = 0.99
    """Discount factor in eq. 3-5, in [0, 1]."""
    lr: float = 1e-4
    """Adam learning rate, > 0."""
    lr_end: float | None = None
    """Final learning rate of a linear decay from ``lr`` over ``lr_decay_steps`` agent steps,
    > 0; None (the default): ``lr`` throughout."""
    lr_decay_steps: int = 0
    """Agent steps of that decay, >= 1 when ``lr_end`` is set (then flat at ``lr_end``)."""
    batch_size: int = 32
    """Transitions per gradient step (N_b in the brief), >= 1."""
    buffer_size: int = 100_000
    """Replay capacity in transitions, >= batch_size."""
    learning_starts: int = 1_000
    """Transitions in replay before the first update, in [batch_size, buffer_size]. A frame
    buffer that already evicts (very short episodes) counts as warmed up too."""
    train_every: int = 4
    """Agent steps between gradient updates, >= 1."""
    gradient_steps: int = 1
    """Gradient steps per update, >= 1."""
    target_update: int = 1_000
    """Agent steps between target-network syncs, >= 1."""
    n_step: int = 1
    """Multi-step returns, an extra beyond the brief (1, the default: eq. 4/5 as written):
    y = sum_{k<m} gamma^k r_{t+k} + gamma^m (1 - terminated) Q(s_{t+m}, .), with m = n_step,
    or fewer where the episode ends (terminated or truncated) or the replay's newest
    transition comes first; >= 1."""
    per_alpha: float = 0.0
    """Prioritized replay, an extra beyond the brief: the priority exponent alpha of
    proportional prioritization (Schaul et al., 2016), in [0, 1]; 0 (the default) is uniform
    replay as in the brief. A transition is drawn with probability proportional to
    (|TD error| + 1e-6) ** alpha, a new one at the largest priority so far
    (dqnlib.replay.PrioritizedReplay)."""
    per_beta: float = 0.4
    """Importance-sampling exponent beta of prioritized replay at the start, in [0, 1]; each
    sample's loss is weighted by (N P(i)) ** -beta over the batch's largest weight. Used only
    when per_alpha > 0."""
    per_beta_steps: int = 0
    """Agent steps over which beta rises linearly from per_beta to 1, >= 0 (0: per_beta
    throughout)."""
    tau: float = 1.0
    """Sync weight, in (0, 1]: 1.0 hard copy; < 1 Polyak: theta' <- tau*theta + (1-tau)*theta'.
    The sync (hard or Polyak) runs once every ``target_update`` agent steps, not every step
    (as in Stable-Baselines3 and CleanRL): after n steps the target has moved a fraction
    1 - (1 - tau)**(n // target_update) of the way. For per-step Polyak averaging (e.g.
    ``tau=0.005``) set ``target_update=1``."""
    eps_start: float = 1.0
    """Initial epsilon of epsilon-greedy exploration, in [0, 1]."""
    eps_end: float = 0.05
    """Final epsilon, in [0, eps_start]."""
    eps_decay_steps: int = 50_000
    """Agent steps of the linear decay from eps_start to eps_end, >= 0 (0: eps_end at once)."""
    loss: str = "huber"
    """TD loss: 'huber' (smooth L1, delta 1) or 'mse' (eq. 4 as written)."""
    grad_clip: float | None = 10.0
    """Max global gradient norm, or None for no clipping."""
    seed: int = 0
    """Seed of torch, the agent's exploration RNG, replay sampling and training episodes, an
    integer in [0, 2**32)."""
    double: bool = False
    """Double DQN target (eq. 5) instead of DQN's max (eq. 4)."""
    dueling: bool = False
    """Dueling head (eq. 7) instead of a plain Q head."""
    conv: tuple[tuple[int, int, int], ...] = NATURE_CONV
    """Conv trunk for image observations: (out_channels, kernel, stride) per layer."""
    hidden: tuple[int, ...] = (512,)
    """Hidden layer sizes of the MLP head (images) or of the whole MLP (vectors)."""
    map_conv: tuple[tuple[int, int, int], ...] = ()
    """Conv layers over the local map of a vector observation that is 3 pose values followed by a
    flattened square map (the robot's ``PoseAndLocalMapInline``): (out_channels, kernel, stride)
    per layer, 'same' padding; their features and the pose then go through ``hidden``. Empty
    (the default): the whole vector goes through the MLP."""
    dropout: float = 0.0
    """Dropout probability after each hidden layer of the head (both streams of a dueling head),
    in [0, 1); 0 (the default) adds no layer. Active only in the update's gradient pass: acting,
    evaluation and the no-grad target passes use the net in eval mode."""
    bf16: bool = False
    """Run the conv net's forward and backward passes under bfloat16 autocast on CPUs that
    have bf16 units (weights, optimizer state and the TD target stay float32)."""
    extra: dict[str, Any] = field(default_factory=dict, compare=False, hash=False)
    """Free-form notes saved with the run (not used by the agent)."""

    def __post_init__(self) -> None:
        self._coerce_scalars()
        self._check_ranges()
        self._normalise_layers()

    def _bad(self, name: str, why: str) -> ValueError:
        return ValueError(f"{name}={getattr(self, name)!r} is out of range: {why}")

    def _coerce_scalars(self) -> None:
        """Every flag a bool, every number a plain float or int (a ValueError names the field)."""
        for name in ("double", "dueling", "bf16"):
            object.__setattr__(self, name, check_bool(name, getattr(self, name)))
        for name in ("gamma", "lr", "tau", "eps_start", "eps_end", "dropout", "per_alpha",
                     "per_beta"):  # fmt: skip
            object.__setattr__(self, name, check_real(name, getattr(self, name)))
        for name in ("lr_end", "grad_clip"):
            v = getattr(self, name)
            if v is not None:
                if not is_real(v):
                    raise ValueError(f"{name}={v!r} is not allowed: must be a number > 0 or None")
                object.__setattr__(self, name, float(v))
        for name in ("batch_size", "buffer_size", "learning_starts", "train_every",
                     "gradient_steps", "target_update", "n_step", "eps_decay_steps",
                     "lr_decay_steps", "per_beta_steps", "seed"):  # fmt: skip
            object.__setattr__(self, name, check_int(name, getattr(self, name)))

    def _check_ranges(self) -> None:
        bad = self._bad
        for name in ("gamma", "eps_start", "eps_end", "per_alpha", "per_beta"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise bad(name, "must be in [0, 1]")
        if not self.lr > 0:
            raise bad("lr", "must be a finite number > 0")
        if self.lr_end is not None and not self.lr_end > 0:
            raise bad("lr_end", "must be a finite number > 0, or None for a constant lr")
        if self.lr_decay_steps < 0:
            raise bad("lr_decay_steps", "must be an integer >= 0")
        if self.lr_end is not None and self.lr_decay_steps < 1:
            raise bad("lr_decay_steps", f"must be >= 1 when lr_end is set ({self.lr_end})")
        if not (0.0 < self.tau <= 1.0):
            raise bad("tau", "must be in (0, 1]")
        if not (0.0 <= self.dropout < 1.0):
            raise bad("dropout", "must be in [0, 1)")
        for name in ("batch_size", "train_every", "gradient_steps", "target_update", "n_step"):
            if getattr(self, name) < 1:
                raise bad(name, "must be an integer >= 1")
        for name in ("learning_starts", "eps_decay_steps", "per_beta_steps"):
            if getattr(self, name) < 0:
                raise bad(name, "must be an integer >= 0")
        if not 0 <= self.seed < 2**32:
            raise bad("seed", "must be an integer in [0, 2**32)")
        if self.buffer_size < self.batch_size:
            raise bad("buffer_size", f"must be >= batch_size ({self.batch_size})")
        if self.learning_starts < self.batch_size:
            raise bad("learning_starts", f"must be >= batch_size ({self.batch_size})")
        if self.learning_starts > self.buffer_size:  # replay would never fill: no update, ever
            raise bad("learning_starts", f"must be <= buffer_size ({self.buffer_size})")
        if self.eps_end > self.eps_start:
            raise bad("eps_end", f"must be <= eps_start ({self.eps_start})")
        if not isinstance(self.loss, str) or self.loss not in LOSSES:
            raise ValueError(f"loss={self.loss!r} is not allowed: choose one of {list(LOSSES)}")
        if self.grad_clip is not None and not self.grad_clip > 0:
            raise bad("grad_clip", "must be > 0 or None")
        if not isinstance(self.extra, dict):
            raise ValueError(f"extra={self.extra!r} is not allowed: must be a dict")

    def _normalise_layers(self) -> None:
        """conv, map_conv and hidden as tuples of ints: JSON gives lists back, and a loaded
        config must equal the saved one."""
        layers_ok = isinstance(self.conv, list | tuple) and all(
            isinstance(layer, list | tuple) and len(layer) == 3 and all(map(is_int, layer))
            for layer in self.conv
        )
        if not layers_ok:
            raise ValueError(
                f"conv={self.conv!r} is not allowed: a list of [out_channels, kernel, stride] "
                "integer triples"
            )
        conv = tuple(tuple(int(x) for x in layer) for layer in self.conv)
        if any(min(layer) < 1 for layer in conv):
            raise self._bad("conv", "each layer must be (out_channels, kernel, stride), all >= 1")
        map_ok = isinstance(self.map_conv, list | tuple) and all(
            isinstance(layer, list | tuple) and len(layer) == 3 and all(map(is_int, layer))
            and min(layer) >= 1
            for layer in self.map_conv
        )  # fmt: skip
        if not map_ok:
            raise ValueError(
                f"map_conv={self.map_conv!r} is not allowed: a list of [out_channels, kernel, "
                "stride] triples of integers >= 1, or [] for none"
            )
        object.__setattr__(self, "map_conv", tuple(tuple(map(int, x)) for x in self.map_conv))
        if not (isinstance(self.hidden, list | tuple) and all(map(is_int, self.hidden))):
            raise ValueError(
                f"hidden={self.hidden!r} is not allowed: a list of integer layer sizes, "
                "e.g. [256, 256]"
            )
        hidden = tuple(int(h) for h in self.hidden)
        if any(h < 1 for h in hidden):
            raise self._bad("hidden", "layer sizes must be >= 1")
        object.__setattr__(self, "conv", conv)
        object.__setattr__(self, "hidden", hidden)

    def build_qnet(self, obs_shape: tuple[int, ...], n_actions: int) -> torch.nn.Module:
        """The Q-network this config describes, for observations of ``obs_shape`` and
        ``n_actions`` actions (a CNN for images, an MLP for vectors; see ``networks.build_qnet``).

        >>> DQNConfig(conv=(), hidden=(8,)).build_qnet((3,), 2)(torch.zeros(1, 3)).shape
        torch.Size([1, 2])
        """
        return build_qnet(
            obs_shape, n_actions, self.conv, self.hidden, self.dueling, self.map_conv, self.dropout
        )

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict of every field."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> DQNConfig:
        """Inverse of :meth:`to_dict`; unknown keys are an error that names them."""
        if not isinstance(d, dict):
            raise ValueError(f"a DQNConfig is read from a dict of its fields, got {d!r}")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"unknown DQNConfig field(s) {unknown}; valid: {sorted(names)}")
        return cls(**d)

    def replace(self, **changes: Any) -> DQNConfig:
        """A copy with some fields changed (validated again)."""
        names = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(changes) - names)
        if unknown:
            raise ValueError(f"unknown DQNConfig field(s) {unknown}; valid: {sorted(names)}")
        return dataclasses.replace(self, **changes)


PRESETS: dict[str, dict[str, bool]] = {
    "dqn": {"double": False, "dueling": False},
    "double": {"double": True, "dueling": False},
    "dueling": {"double": False, "dueling": True},
    "double_dueling": {"double": True, "dueling": True},
}


def preset(name: str, **overrides: Any) -> DQNConfig:
    """The config of a named method, with optional field overrides.

    >>> preset("dueling").dueling
    True
    >>> preset("rainbow")
    Traceback (most recent call last):
        ...
    ValueError: unknown method 'rainbow'; valid: ['dqn', 'double', 'dueling', 'double_dueling']
    """
    if not isinstance(name, str) or name not in PRESETS:
        raise ValueError(f"unknown method {name!r}; valid: {list(PRESETS)}")
    return DQNConfig().replace(**{**PRESETS[name], **overrides})


def method_name(cfg: DQNConfig) -> str:
    """The preset name matching a config's double/dueling flags.

    >>> method_name(DQNConfig(double=True, dueling=True))
    'double_dueling'
    """
    for name, flags in PRESETS.items():
        if flags == {"double": cfg.double, "dueling": cfg.dueling}:
            return name
    raise AssertionError("unreachable")
