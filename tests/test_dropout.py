"""Dropout in the Q-net's head (DQNConfig.dropout): off by default, only in the gradient pass."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from dqnlib.agent import DQNAgent
from dqnlib.config import DQNConfig
from dqnlib.networks import build_qnet
from dqnlib.replay import Batch
from dqnlib.runs import load_policy, save_model


def _dropouts(net: nn.Module) -> list[float]:
    return [m.p for m in net.modules() if isinstance(m, nn.Dropout)]


def test_default_adds_no_layer_and_keeps_the_weight_names():
    net = build_qnet((4, 84, 84), 5, ((16, 8, 4), (32, 4, 2)), (256,), True)
    assert _dropouts(net) == []
    # the names saved runs' model.pt files use
    assert [k for k in net.state_dict() if k.startswith("head")] == [
        "head.value.0.weight", "head.value.0.bias", "head.value.2.weight", "head.value.2.bias",
        "head.advantage.0.weight", "head.advantage.0.bias",
        "head.advantage.2.weight", "head.advantage.2.bias",
    ]  # fmt: skip


def test_one_dropout_after_each_hidden_layer_of_each_stream():
    dueling = build_qnet((6,), 3, (), (16, 8), True, dropout=0.25)
    assert _dropouts(dueling) == [0.25] * 4  # 2 hidden layers x 2 streams
    plain = build_qnet((4, 84, 84), 5, ((16, 8, 4),), (32,), False, dropout=0.5)
    assert _dropouts(plain) == [0.5]
    # Linear, ReLU, Dropout, Linear: nothing after the output layer
    assert [type(m).__name__ for m in plain.head] == ["Linear", "ReLU", "Dropout", "Linear"]


@pytest.mark.parametrize("p", [1.0, -0.1, float("nan"), True])
def test_bad_dropout_names_the_value(p):
    with pytest.raises(ValueError, match="dropout"):
        DQNConfig(dropout=p)


def _batch(n: int = 16, dim: int = 6) -> Batch:
    g = torch.Generator().manual_seed(1)
    return Batch(
        obs=torch.randn(n, dim, generator=g),
        actions=torch.randint(0, 3, (n,), generator=g),
        rewards=torch.randn(n, generator=g),
        next_obs=torch.randn(n, dim, generator=g),
        terminated=torch.zeros(n),
    )


def test_acting_is_deterministic_and_only_the_grad_pass_drops_units():
    cfg = DQNConfig(hidden=(64,), dropout=0.5, double=True, dueling=True, lr=1e-3)
    agent = DQNAgent((6,), 3, cfg, device="cpu")
    obs = np.linspace(-1, 1, 6).astype(np.float32)
    q1, q2 = agent.q_values(obs), agent.q_values(obs)
    assert np.array_equal(q1, q2)  # eval mode: no units dropped when acting
    # in train mode the same input gives different outputs (half the hidden units dropped)
    agent.online.train()
    x = torch.as_tensor(obs).unsqueeze(0).repeat(8, 1)
    out = agent.online(x)
    assert not torch.allclose(out[0], out[1])
    agent.online.eval()
    agent.update(_batch())
    assert not agent.online.training and not agent.target.training  # back in eval mode
    assert np.array_equal(agent.q_values(obs), agent.q_values(obs))


def test_a_saved_dropout_policy_loads_in_eval_mode(tmp_path):
    cfg = DQNConfig(hidden=(32,), dropout=0.3, dueling=True)
    agent = DQNAgent((6,), 3, cfg, device="cpu")
    w = {k: v.half() for k, v in agent.online.state_dict().items()}
    save_model(tmp_path / "model.pt", (6,), 3, cfg, {"best": w})
    policy = load_policy(tmp_path, "best", device="cpu")
    assert not policy.net.training and _dropouts(policy.net) == [0.3, 0.3]
    obs = np.ones(6, dtype=np.float32)
    assert np.array_equal(policy.q_values(obs), policy.q_values(obs))


@pytest.mark.parametrize("p", [0.0, 0.5])
def test_the_update_drops_units_only_with_dropout(p):
    # Two identical agents, one batch, different torch RNG draws: the losses differ only when
    # the gradient pass applies dropout.
    cfg = DQNConfig(hidden=(64,), dropout=p, double=True, dueling=True)
    losses = []
    for draw in (1, 2):
        agent = DQNAgent((6,), 3, cfg, device="cpu")
        torch.manual_seed(draw)
        losses.append(agent.update(_batch()))
    assert (losses[0] != losses[1]) == (p > 0)
