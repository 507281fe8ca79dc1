"""The DQN-family agent: TD target (eq. 4 / eq. 5), epsilon-greedy acting, update, target sync.

>>> import torch
>>> td_target(torch.tensor([1.0]), torch.tensor([0.0]), torch.tensor([[2.0, 3.0]]), gamma=0.5)
tensor([2.5000])
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
import torch.nn.functional as F

from . import kernels
from .config import DQNConfig
from .networks import ConvQNet, default_device, scale_pixels


def td_target(
    rewards: torch.Tensor,
    terminated: torch.Tensor,
    next_q_target: torch.Tensor,
    gamma: float | torch.Tensor,
    next_q_online: torch.Tensor | None = None,
) -> torch.Tensor:
    """Bootstrapped target y for a batch.

    DQN (eq. 4):        y = r + gamma * (1 - terminated) * max_a' Q(s', a'; theta')
    Double DQN (eq. 5): y = r + gamma * (1 - terminated) * Q(s', argmax_a' Q(s', a'; theta); theta')

    Args:
        rewards: (B,) rewards r.
        terminated: (B,) 1.0 where s' is terminal. Truncation (a time limit) is *not* termination:
            pass 0 there so the target still bootstraps.
        next_q_target: (B, A) target-net values Q(s', .; theta').
        gamma: discount factor, or (B,) per-sample discounts (n-step: gamma**m).
        next_q_online: (B, A) online-net values Q(s', .; theta) for Double DQN; None for DQN.
    """
    if next_q_online is None:
        next_v = next_q_target.max(dim=1).values
    else:  # Double DQN: the online net picks a', the target net scores it
        best = next_q_online.argmax(dim=1, keepdim=True)
        next_v = next_q_target.gather(1, best).squeeze(1)
    return rewards + gamma * (1.0 - terminated) * next_v


def linear_epsilon(step: int, start: float, end: float, decay_steps: int) -> float:
    """Epsilon decayed linearly from ``start`` to ``end`` over ``decay_steps`` steps, then flat.

    >>> [linear_epsilon(s, 1.0, 0.1, 10) for s in (0, 5, 10, 99)]
    [1.0, 0.55, 0.1, 0.1]
    """
    if decay_steps <= 0 or step >= decay_steps:
        return end
    return start + (end - start) * (step / decay_steps)


class DQNAgent:
    """Online net, target net and optimizer; Double and Dueling are flags of the config.

    >>> agent = DQNAgent((4,), 2, DQNConfig(hidden=(8,), batch_size=2, learning_starts=2))
    >>> agent.act(np.zeros(4, np.float32), epsilon=0.0) in (0, 1)
    True
    """

    def __init__(
        self,
        obs_shape: Sequence[int],
        n_actions: int,
        config: DQNConfig,
        device: torch.device | str | None = None,
    ):
        self.config = config
        self.obs_shape = tuple(obs_shape)
        self.n_actions = int(n_actions)
        self.device = torch.device(device) if device is not None else default_device()
        torch.manual_seed(config.seed)
        # eval mode except in the update's gradient pass (matters only with config.dropout)
        self.online = self._build().to(self.device).eval()
        self.target = self._build().to(self.device).eval()
        self.target.load_state_dict(self.online.state_dict())
        self.target.requires_grad_(False)
        self.optimizer = kernels.adam(self.online.parameters(), config.lr, self.device)
        self.rng = np.random.default_rng(config.seed)  # exploration only
        self.updates = 0
        self.td_errors: torch.Tensor | None = None  # of the last prioritized batch

    def _build(self) -> torch.nn.Module:
        return self.config.build_qnet(self.obs_shape, self.n_actions)

    def _autocast(self):
        """bfloat16 autocast when the config asks for it (conv nets; a no-op context else)."""
        return torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.config.bf16)

    def epsilon(self, step: int) -> float:
        """The exploration rate of the config's schedule at agent step ``step``."""
        c = self.config
        return linear_epsilon(step, c.eps_start, c.eps_end, c.eps_decay_steps)

    def learning_rate(self, step: int) -> float:
        """The config's learning rate at agent step ``step``: ``lr``, or its linear decay to
        ``lr_end`` over ``lr_decay_steps`` steps (the same schedule shape as epsilon's)."""
        c = self.config
        if c.lr_end is None:
            return c.lr
        return linear_epsilon(step, c.lr, c.lr_end, c.lr_decay_steps)

    def set_step(self, step: int) -> None:
        """Bring the step-dependent optimizer settings (the learning rate) to agent step
        ``step``; the training loop calls it before each update, so a resumed run continues
        the schedule where it was."""
        if self.config.lr_end is None:
            return
        lr = self.learning_rate(step)
        for g in self.optimizer.param_groups:
            g["lr"] = lr

    @torch.inference_mode()
    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q(s, .) of the online net for one observation."""
        x = torch.as_tensor(np.asarray(obs), device=self.device).unsqueeze(0)
        with self._autocast():
            return self.online(x)[0].float().cpu().numpy()

    def act(self, obs: np.ndarray, epsilon: float) -> int:
        """Epsilon-greedy action (eq. 1 with probability 1 - epsilon)."""
        if self.rng.random() < epsilon:
            return int(self.rng.integers(self.n_actions))
        with torch.inference_mode(), self._autocast():  # one host copy: the action index
            x = torch.as_tensor(np.asarray(obs), device=self.device).unsqueeze(0)
            return int(self.online(x)[0].argmax())

    def act_batch(self, obs: Sequence[np.ndarray], epsilon: float) -> list[int]:
        """Epsilon-greedy actions of several envs' observations: each env draws its own coin
        (and random action), in env order, as :meth:`act` does; the greedy ones share one
        batched forward pass.

        >>> agent = DQNAgent((4,), 2, DQNConfig(hidden=(8,)))
        >>> [a in (0, 1) for a in agent.act_batch([np.zeros(4, np.float32)] * 3, 0.5)]
        [True, True, True]
        """
        actions: list[int | None] = []
        for _ in obs:
            explore = self.rng.random() < epsilon
            actions.append(int(self.rng.integers(self.n_actions)) if explore else None)
        greedy = [i for i, a in enumerate(actions) if a is None]
        if greedy:
            with torch.inference_mode(), self._autocast():
                x = torch.as_tensor(np.stack([np.asarray(obs[i]) for i in greedy]),
                                    device=self.device)  # fmt: skip
                best = self.online(x).argmax(dim=1).tolist()
            for i, a in zip(greedy, best, strict=True):
                actions[i] = int(a)
        return actions  # type: ignore[return-value]

    def update(self, batch) -> float:
        """One gradient step on a replay batch; returns the loss value. A prioritized batch
        (``batch.weights`` set) weights each sample's loss and leaves its ``|y - Q(s, a)|`` in
        ``self.td_errors`` for the new priorities."""
        c = self.config
        with self._autocast():
            drop = c.dropout > 0  # dropout in this pass only (no mode switch without it)
            if drop:
                self.online.train()
            q = self.online(batch.obs).gather(1, batch.actions.view(-1, 1)).squeeze(1)  # Q(s,a)
            if drop:
                self.online.eval()
            with torch.no_grad():  # a separate pass: fusing it with the grad pass was slower
                # Double feeds next_obs to both nets: scale its pixels once, not in each net
                pixels = c.double and isinstance(self.online, ConvQNet)
                next_obs = scale_pixels(batch.next_obs) if pixels else batch.next_obs
                next_q_target = self.target(next_obs)
                next_q_online = self.online(next_obs) if c.double else None
        q = q.float()
        with torch.no_grad():
            next_q_online = next_q_online.float() if next_q_online is not None else None
            gamma = c.gamma if batch.discount is None else batch.discount  # n-step: gamma**m
            y = td_target(
                batch.rewards, batch.terminated, next_q_target.float(), gamma, next_q_online
            )
        if batch.weights is None:
            loss = F.smooth_l1_loss(q, y) if c.loss == "huber" else F.mse_loss(q, y)
        else:  # prioritized replay: each sample's loss weighted, its |TD error| kept
            each = (F.smooth_l1_loss(q, y, reduction="none") if c.loss == "huber"
                    else F.mse_loss(q, y, reduction="none"))  # fmt: skip
            loss = (batch.weights * each).mean()
            self.td_errors = (y - q.detach()).abs()
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if c.grad_clip is not None:
            torch.nn.utils.clip_grad_norm_(self.online.parameters(), c.grad_clip)
        self.optimizer.step()
        self.updates += 1
        return float(loss.detach())

    @torch.no_grad()
    def sync_target(self) -> None:
        """Hard copy (tau = 1) or Polyak average of the online weights into the target net."""
        tau = self.config.tau
        if tau >= 1.0:
            self.target.load_state_dict(self.online.state_dict())
            return
        for p_t, p in zip(self.target.parameters(), self.online.parameters(), strict=True):
            p_t.mul_(1.0 - tau).add_(p, alpha=tau)

    def state_dict(self) -> dict:
        """Everything needed to continue training (not the replay buffer)."""
        return {
            "online": self.online.state_dict(),
            "target": self.target.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "updates": self.updates,
            "rng": self.rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict) -> None:
        self.online.load_state_dict(state["online"])
        self.target.load_state_dict(state["target"])
        # Adam's kernel is this process's choice (dqnlib.kernels), not the saved run's.
        fused = [g.get("fused") for g in self.optimizer.param_groups]
        self.optimizer.load_state_dict(state["optimizer"])
        for g, f in zip(self.optimizer.param_groups, fused, strict=True):
            g["fused"] = f
        self.updates = int(state["updates"])
        self.rng.bit_generator.state = state["rng"]
