"""Tests of the DQN core: the TD target (eq. 4 / 5), the dueling head (eq. 7), the maximization
bias Double DQN removes, config validation, the networks, and a short CartPole run that learns.

Every expected number is worked out by hand in a comment next to the assertion.
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch

from dqnlib import kernels
from dqnlib.agent import DQNAgent, linear_epsilon, td_target
from dqnlib.config import DQNConfig, method_name, preset
from dqnlib.evaluate import eval_seeds, evaluate
from dqnlib.networks import ConvQNet, DuelingHead, MLPQNet, build_qnet
from dqnlib.replay import Batch
from dqnlib.runs import load_policy
from dqnlib.train import train


def quiet(*_args, **_kwargs) -> None:
    pass


# --- 1. TD target ------------------------------------------------------------------------------

# 4 transitions, 3 actions, gamma = 0.9.
#   0: ordinary                      r = 1.0
#   1: ordinary                      r = 0.5
#   2: terminated (s' terminal)      r = -1.0  -> y = r, no bootstrap
#   3: truncated by a time limit     r = 2.0   -> terminated = 0, so it still bootstraps
GAMMA = 0.9
REWARDS = torch.tensor([1.0, 0.5, -1.0, 2.0])
TERMINATED = torch.tensor([0.0, 0.0, 1.0, 0.0])
NEXT_Q_TARGET = torch.tensor(  # Q(s', .; theta'): argmax per row = 2, 0, 2, 1
    [[1.0, 2.0, 3.0], [4.0, 0.0, 1.0], [5.0, 6.0, 7.0], [0.0, 10.0, 2.0]]
)
NEXT_Q_ONLINE = torch.tensor(  # Q(s', .; theta): argmax per row = 0, 2, 2, 2 (differs in 0, 1, 3)
    [[3.0, 2.0, 1.0], [1.0, 0.0, 5.0], [0.0, 0.0, 9.0], [0.0, 1.0, 7.0]]
)


def test_td_target_dqn_by_hand():
    # eq. 4: y = r + gamma (1 - term) max_a' Q_target(s', a')
    #   0: 1.0 + 0.9 * 3  = 3.7
    #   1: 0.5 + 0.9 * 4  = 4.1
    #   2: -1.0 (terminated: the 7 is ignored)
    #   3: 2.0 + 0.9 * 10 = 11.0 (truncated, still bootstraps)
    y = td_target(REWARDS, TERMINATED, NEXT_Q_TARGET, GAMMA)
    torch.testing.assert_close(y, torch.tensor([3.7, 4.1, -1.0, 11.0]))


def test_td_target_double_by_hand():
    # eq. 5: the online net picks a' (0, 2, 2, 2), the target net scores it
    #   0: 1.0 + 0.9 * Q_target[0, 0] = 1.0 + 0.9 * 1 = 1.9
    #   1: 0.5 + 0.9 * Q_target[1, 2] = 0.5 + 0.9 * 1 = 1.4
    #   2: -1.0 (terminated)
    #   3: 2.0 + 0.9 * Q_target[3, 2] = 2.0 + 0.9 * 2 = 3.8
    y = td_target(REWARDS, TERMINATED, NEXT_Q_TARGET, GAMMA, next_q_online=NEXT_Q_ONLINE)
    torch.testing.assert_close(y, torch.tensor([1.9, 1.4, -1.0, 3.8]))
    # Not the max of the online values either (that would be 1 + 0.9 * 3 = 3.7 in row 0).
    assert not torch.allclose(y, td_target(REWARDS, TERMINATED, NEXT_Q_ONLINE, GAMMA))


def test_td_target_terminated_ignores_next_values():
    big = torch.full((4, 3), 1e6)
    y = td_target(REWARDS, torch.ones(4), big, GAMMA, next_q_online=big)
    torch.testing.assert_close(y, REWARDS)


def _linear_agent(double: bool, loss: str, **kw) -> DQNAgent:
    """A DQNAgent whose online and target nets are 2x2 linear maps with hand-set weights.

    online: Q(s) = I s            -> Q(s, .) = s
    target: Q(s) = diag(1, 3) s   -> Q(s, .) = (s_0, 3 s_1)
    """
    cfg = DQNConfig(
        hidden=(),
        gamma=0.5,
        loss=loss,
        double=double,
        batch_size=2,
        learning_starts=2,
        lr=1e-3,
        **kw,
    )
    agent = DQNAgent((2,), 2, cfg, device="cpu")
    online, target = agent.online.head[0], agent.target.head[0]
    with torch.no_grad():
        online.weight.copy_(torch.eye(2))
        online.bias.zero_()
        target.weight.copy_(torch.diag(torch.tensor([1.0, 3.0])))
        target.bias.zero_()
    return agent


# Two transitions (gamma 0.5):
#   0: s = (1, 2), a = 1, r = 1.0, s' = (2, 1), not terminated
#      Q(s, a; online) = s_1 = 2
#      target net at s' = (2, 3): DQN max = 3 -> y = 1 + 0.5 * 3 = 2.5, error 2 - 2.5 = -0.5
#      online net at s' = (2, 1) picks a' = 0, target scores it 2 -> Double y = 1 + 0.5 * 2 = 2.0,
#      error 0
#   1: s = (3, 0), a = 0, r = -1.0, s' = (0, 2), terminated -> y = -1 for both
#      Q(s, a; online) = 3, error 3 - (-1) = 4
# MSE:   DQN (0.25 + 16) / 2 = 8.125     Double (0 + 16) / 2 = 8.0
# Huber (delta 1: 0.5 x^2 if |x| <= 1 else |x| - 0.5):
#        DQN (0.125 + 3.5) / 2 = 1.8125  Double (0 + 3.5) / 2 = 1.75
UPDATE_BATCH = Batch(
    obs=torch.tensor([[1.0, 2.0], [3.0, 0.0]]),
    actions=torch.tensor([1, 0]),
    rewards=torch.tensor([1.0, -1.0]),
    next_obs=torch.tensor([[2.0, 1.0], [0.0, 2.0]]),
    terminated=torch.tensor([0.0, 1.0]),
)


@pytest.mark.parametrize(
    "double, loss, expected",
    [
        (False, "mse", 8.125),
        (False, "huber", 1.8125),
        (True, "mse", 8.0),
        (True, "huber", 1.75),
    ],
)
def test_agent_update_loss_by_hand(double, loss, expected):
    agent = _linear_agent(double, loss)
    before = agent.online.head[0].weight.detach().clone()
    value = agent.update(UPDATE_BATCH)
    assert value == pytest.approx(expected, rel=1e-6)
    assert agent.updates == 1
    assert not torch.equal(before, agent.online.head[0].weight)  # a gradient step was taken
    # The target net is not trained by update.
    torch.testing.assert_close(agent.target.head[0].weight, torch.diag(torch.tensor([1.0, 3.0])))


@pytest.mark.parametrize("fused", [False, True])
def test_first_adam_step_moves_each_weight_by_lr_against_its_gradient_sign(fused, monkeypatch):
    # DQN, MSE, the batch above: dL/dq = 2 (q - y) / 2 = -0.5 (sample 0, action 1, s = (1, 2))
    # and 4 (sample 1, action 0, s = (3, 0)), so grad W[0] = 4 (3, 0) = (12, 0), b[0] = 4,
    # grad W[1] = -0.5 (1, 2) = (-0.5, -1), b[1] = -0.5 (clipping to norm 10 keeps the signs).
    # Adam's first step is -lr m/sqrt(v) = -lr sign(g) (bias-corrected, eps 1e-8 negligible);
    # a zero gradient (W[0, 1]) does not move.
    monkeypatch.setattr(kernels, "FAST_KERNELS", fused)  # fast kernels: fused Adam
    agent = _linear_agent(double=False, loss="mse")
    agent.update(UPDATE_BATCH)
    lr = 1e-3
    w, b = agent.online.head[0].weight.detach(), agent.online.head[0].bias.detach()
    torch.testing.assert_close(w, torch.tensor([[1 - lr, 0.0], [lr, 1 + lr]]), atol=1e-8, rtol=0)
    torch.testing.assert_close(b, torch.tensor([-lr, lr]), atol=1e-8, rtol=0)
    assert agent.optimizer.defaults["fused"] is (True if fused else None)


def test_sync_target_hard_and_polyak():
    agent = _linear_agent(double=False, loss="mse")
    agent.sync_target()  # tau = 1: a copy
    torch.testing.assert_close(agent.target.head[0].weight, torch.eye(2))

    polyak = DQNAgent((2,), 2, DQNConfig(hidden=(), tau=0.25), device="cpu")
    with torch.no_grad():
        polyak.online.head[0].weight.fill_(1.0)
        polyak.target.head[0].weight.fill_(-1.0)
    polyak.sync_target()
    # 0.25 * 1 + 0.75 * (-1) = -0.5
    torch.testing.assert_close(polyak.target.head[0].weight, torch.full((2, 2), -0.5))


# --- 2. Dueling head ---------------------------------------------------------------------------


def test_dueling_combine_means_over_actions_per_sample():
    value = torch.tensor([[1.0], [10.0]])
    advantage = torch.tensor([[1.0, 2.0, 3.0], [4.0, 8.0, 0.0]])
    # Per-sample action means: 2 and 4.
    #   Q_0 = 1  + (1, 2, 3) - 2 = (0, 1, 2)
    #   Q_1 = 10 + (4, 8, 0) - 4 = (10, 14, 6)
    expected = torch.tensor([[0.0, 1.0, 2.0], [10.0, 14.0, 6.0]])
    head = DuelingHead(4, 3)
    q = head.combine(value, advantage)
    torch.testing.assert_close(q, expected)

    # The known bug, averaging over the batch too: mean of all six = 18 / 6 = 3 ->
    #   (-1, 0, 1) and (11, 15, 7): different, so the test above catches it.
    batch_mean = value + advantage - advantage.mean()
    torch.testing.assert_close(batch_mean, torch.tensor([[-1.0, 0.0, 1.0], [11.0, 15.0, 7.0]]))
    assert not torch.allclose(batch_mean, expected)
    # Averaging over the batch dimension only (column means 2.5, 5, 1.5) is wrong as well.
    per_column = value + advantage - advantage.mean(dim=0, keepdim=True)
    assert not torch.allclose(per_column, expected)


def test_dueling_forward_uses_both_streams():
    torch.manual_seed(0)
    head = DuelingHead(5, 4, hidden=(8,))
    x = torch.randn(6, 5)
    q = head(x)
    torch.testing.assert_close(q, head.combine(head.value(x), head.advantage(x)))
    # Identifiability of eq. 7: mean_a Q(s, a) = V(s), sample by sample.
    torch.testing.assert_close(q.mean(dim=1, keepdim=True), head.value(x))

    net = MLPQNet(5, 4, hidden=(8,), dueling=True)
    assert isinstance(net.head, DuelingHead)
    assert net(x).shape == (6, 4)


# --- 3. Maximization bias (why Double DQN exists) ----------------------------------------------


def _bias_mdp(double: bool, runs: int = 1000, episodes: int = 1000, seed: int = 0):
    """Sutton & Barto's Fig. 6.5 MDP, learned off-policy by tabular Q-learning (targets from
    ``td_target``), ``runs`` independent runs at once.

    A --right--> end (r = 0);  A --left--> B (r = 0);  B --any of 10 actions--> end,
    r ~ N(-0.1, 1). gamma = 1, so the true values are Q(B, a) = V(B) = -0.1, Q(A, left) = -0.1
    and Q(A, right) = 0: going right is optimal.

    Behaviour is uniform random (both A actions, all B actions), so every estimate gets updates
    and the only difference is the target: DQN's max (eq. 4) or, for ``double``, two tables, each
    updated on its own half of the data, one picking a' and the other scoring it (eq. 5 with the
    two tables as theta and theta'). Step size alpha = 0.1.

    Returns (Q(A, left), Q(A, right), V(B) estimate) per run.
    """
    alpha, n_b = 0.1, 10
    g = torch.Generator().manual_seed(seed)
    q_a = torch.zeros(2, runs, 2)  # [table, run, action]; action 0 right, 1 left
    q_b = torch.zeros(2, runs, n_b)
    rows = torch.arange(runs)
    zeros = torch.zeros(runs)

    def table() -> torch.Tensor:  # which table each run updates
        if double:
            return torch.randint(2, (runs,), generator=g)
        return torch.zeros(runs, dtype=torch.long)

    for _ in range(episodes):
        a = torch.randint(2, (runs,), generator=g)
        left = a == 1
        i = table()
        if double:
            y = td_target(zeros, (~left).float(), q_b[1 - i, rows], 1.0, next_q_online=q_b[i, rows])
        else:
            y = td_target(zeros, (~left).float(), q_b[i, rows], 1.0)
        q_a[i, rows, a] += alpha * (y - q_a[i, rows, a])
        # Runs that went left act in B; the episode ends (terminated: y = r).
        b = torch.randint(n_b, (runs,), generator=g)
        r = -0.1 + torch.randn(runs, generator=g)
        i = table()
        y = td_target(r, torch.ones(runs), q_b[i, rows], 1.0)
        q_b[i, rows, b] += torch.where(left, alpha * (y - q_b[i, rows, b]), zeros)

    if double:
        qa = q_a.mean(dim=0)
        v_b = q_b[1, rows, q_b[0].argmax(dim=1)]  # the double estimate of max_a Q(B, a)
    else:
        qa = q_a[0]
        v_b = q_b[0].max(dim=1).values
    return qa[:, 1], qa[:, 0], v_b


def test_maximization_bias_dqn_overestimates_double_does_not():
    true_q_left = -0.1
    # Each Q(B, a) estimate is an exponential average of N(-0.1, 1) rewards with alpha = 0.1:
    # variance alpha / (2 - alpha) = 0.0526, sd 0.229. E[max of 10 iid N(0, 1)] = 1.539, so
    # DQN's target max_a Q(B, a) averages -0.1 + 1.539 * 0.229 = +0.253: 0.35 above the truth,
    # and above Q(A, right) = 0, so DQN's greedy policy goes left (the wrong way).
    # Double's two tables are built from disjoint samples: Q2(B, argmax Q1(B)) is unbiased.
    predicted_dqn = true_q_left + 1.539 * math.sqrt(0.1 / 1.9)
    assert predicted_dqn == pytest.approx(0.253, abs=1e-3)

    dqn_left, dqn_right, dqn_vb = _bias_mdp(double=False)
    dbl_left, dbl_right, dbl_vb = _bias_mdp(double=True)

    # Means over 1000 runs: standard errors ~0.01, so 0.05 bands are ~5 sigma.
    assert dqn_left.mean().item() == pytest.approx(predicted_dqn, abs=0.05)
    assert dqn_vb.mean().item() == pytest.approx(predicted_dqn, abs=0.05)
    assert dbl_left.mean().item() == pytest.approx(true_q_left, abs=0.05)
    assert dbl_vb.mean().item() == pytest.approx(true_q_left, abs=0.05)
    assert dqn_left.mean() - true_q_left > 0.25  # a clear overestimate
    assert abs(dbl_left.mean() - true_q_left) < 0.25 * (dqn_left.mean() - true_q_left)
    # Q(A, right) is learned exactly (its target is always 0).
    assert torch.all(dqn_right == 0) and torch.all(dbl_right == 0)
    # The consequence: DQN's greedy action in A is "left" in almost every run; Double's rarely.
    assert (dqn_left > dqn_right).float().mean() > 0.9
    assert (dbl_left > dbl_right).float().mean() < 0.5


# --- 4. Learning end to end --------------------------------------------------------------------

CARTPOLE_BUDGET = 15_000
CARTPOLE_GOAL = 150.0


def test_cartpole_learns(tmp_path):
    # A uniformly random policy on CartPole-v1 lasts ~22 steps (return ~22): 24.5 on these seeds.
    rng = np.random.default_rng(0)
    seeds = eval_seeds(10)
    random_res = evaluate(lambda obs: int(rng.integers(2)), lambda: gym.make("CartPole-v1"), seeds)
    assert 10 < random_res["mean"] < 40

    cfg = preset(
        "double_dueling",
        lr=1e-3,
        hidden=(64, 64),
        buffer_size=20_000,
        learning_starts=500,
        batch_size=64,
        train_every=1,
        target_update=250,
        eps_decay_steps=5_000,
        eps_end=0.02,
        seed=0,
    )
    # Measured here (1 thread): the 20-episode training mean passes 150 after 6514 steps (~13 s
    # CPU); the best policy then scores 179 greedy on the 10 held-out seeds. Seeds 1-3: stops
    # at ~5.5k steps (greedy 209, 290) or runs the whole 15k budget (greedy 126 best / 341 final).
    res = train(
        gym.make("CartPole-v1"),
        cfg,
        CARTPOLE_BUDGET,
        tmp_path,
        stop_at=CARTPOLE_GOAL,
        progress=False,
        log=quiet,
    )
    assert res.stop_reason.startswith("goal") or res.steps == CARTPOLE_BUDGET
    policy = load_policy(tmp_path, "best", device="cpu")
    greedy = evaluate(policy, lambda: gym.make("CartPole-v1"), seeds)
    print(
        f"CartPole-v1: greedy {greedy['mean']:.1f} after {res.steps} steps "
        f"({res.stop_reason}) vs random {random_res['mean']:.1f}"
    )
    # Margin: over seeds 0-7 the greedy mean ranged 110-479, so 80 (> 3x random) leaves room
    # for a CPU whose float rounding takes another path.
    assert greedy["mean"] > 80
    assert greedy["mean"] > 3 * random_res["mean"]


# --- 5. Config validation ----------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"gamma": 1.5}, ["gamma=1.5", "[0, 1]"]),
        ({"batch_size": 0}, ["batch_size=0", ">= 1"]),
        ({"loss": "l1"}, ["loss='l1'", "huber", "mse"]),
        ({"eps_start": 0.1, "eps_end": 0.5}, ["eps_end=0.5", "eps_start (0.1)"]),
        ({"lr": -1.0}, ["lr=-1.0", "> 0"]),
        ({"lr": float("nan")}, ["lr=nan"]),
        ({"tau": 0.0}, ["tau=0.0"]),
        ({"learning_starts": 10, "batch_size": 32}, ["learning_starts=10", "batch_size (32)"]),
        ({"buffer_size": 8}, ["buffer_size=8"]),
        ({"buffer_size": 500, "learning_starts": 1000}, ["learning_starts=1000", "(500)"]),
        ({"hidden": (64, 0)}, ["hidden=(64, 0)"]),
        ({"train_every": 1.5}, ["train_every=1.5", "integer"]),
    ],
)
def test_config_rejects_bad_values_naming_field_and_value(kwargs, words):
    with pytest.raises(ValueError) as e:
        DQNConfig(**kwargs)
    for w in words:
        assert w in str(e.value), (w, str(e.value))


def test_preset_unknown_name_lists_valid_ones():
    with pytest.raises(ValueError, match="rainbow") as e:
        preset("rainbow")
    for name in ("dqn", "double", "dueling", "double_dueling"):
        assert repr(name) in str(e.value)


def test_presets_set_the_flags():
    for name, (double, dueling) in {
        "dqn": (False, False),
        "double": (True, False),
        "dueling": (False, True),
        "double_dueling": (True, True),
    }.items():
        cfg = preset(name)
        assert (cfg.double, cfg.dueling) == (double, dueling)
        assert method_name(cfg) == name
    with pytest.raises(ValueError, match="gamma=2"):
        preset("dqn", gamma=2)


def test_from_dict_rejects_unknown_key_and_round_trips_json():
    with pytest.raises(ValueError, match="gama") as e:
        DQNConfig.from_dict({"gama": 0.9})
    assert "gamma" in str(e.value)  # the valid names are listed
    with pytest.raises(ValueError, match="read from a dict of its fields, got None"):
        DQNConfig.from_dict(None)
    with pytest.raises(ValueError, match=r"unknown method \['dqn'\]; valid"):
        preset(["dqn"])
    with pytest.raises(ValueError, match="bogus"):
        DQNConfig().replace(bogus=1)
    cfg = preset("double", hidden=(32, 16), conv=((8, 4, 2),), lr=3e-4)
    back = DQNConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert back == cfg
    assert back.hidden == (32, 16) and back.conv == ((8, 4, 2),)  # lists normalised to tuples
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.gamma = 0.5  # type: ignore[misc]


# --- 6. Epsilon, networks, import --------------------------------------------------------------


def test_linear_epsilon_by_hand():
    # 1.0 -> 0.1 over 100 steps: slope -0.009 per step.
    assert linear_epsilon(0, 1.0, 0.1, 100) == 1.0
    assert linear_epsilon(25, 1.0, 0.1, 100) == pytest.approx(0.775)  # 1 - 0.009 * 25
    assert linear_epsilon(50, 1.0, 0.1, 100) == pytest.approx(0.55)
    assert linear_epsilon(99, 1.0, 0.1, 100) == pytest.approx(0.109)
    assert linear_epsilon(100, 1.0, 0.1, 100) == 0.1
    assert linear_epsilon(10**6, 1.0, 0.1, 100) == 0.1
    assert linear_epsilon(0, 1.0, 0.1, 0) == 0.1  # no decay: the end value at once
    agent = DQNAgent((3,), 2, DQNConfig(hidden=(4,), eps_decay_steps=100, eps_end=0.1))
    assert agent.epsilon(50) == pytest.approx(0.55)


def test_act_greedy_and_random():
    agent = DQNAgent((2,), 2, DQNConfig(hidden=()), device="cpu")
    with torch.no_grad():
        agent.online.head[0].weight.copy_(torch.eye(2))
        agent.online.head[0].bias.zero_()
    obs = np.array([0.0, 1.0], np.float32)  # Q = (0, 1): greedy action 1
    assert all(agent.act(obs, epsilon=0.0) == 1 for _ in range(20))
    actions = [agent.act(obs, epsilon=1.0) for _ in range(200)]
    assert set(actions) == {0, 1}


def test_convqnet_scales_uint8_like_float_over_255():
    torch.manual_seed(0)
    net = ConvQNet((2, 12, 12), 3, conv=((4, 3, 2), (8, 3, 1)), hidden=(16,))
    x = torch.randint(0, 256, (5, 2, 12, 12), dtype=torch.uint8)
    out_u8 = net(x)
    torch.testing.assert_close(out_u8, net(x.float() / 255.0))
    assert not torch.allclose(out_u8, net(x.float()))  # unscaled floats give other values


def test_convqnet_folds_rgb_stacks():
    torch.manual_seed(0)
    net = ConvQNet((2, 12, 12, 3), 4, conv=((4, 3, 2),), hidden=(8,), dueling=True)
    x = torch.randint(0, 256, (3, 2, 12, 12, 3), dtype=torch.uint8)
    # (B, S, H, W, 3) -> (B, 3S, H, W): channel 3*s + c is frame s, colour c.
    folded = x.permute(0, 1, 4, 2, 3).reshape(3, 6, 12, 12).float() / 255.0
    torch.testing.assert_close(net(x), net.head(net.trunk(folded)))
    assert net(x).shape == (3, 4)
    # the replay's channel-first batches (B, S, 3, H, W): the same Q-values bit for bit, the
    # fold a view (no copy of the scaled pixels)
    chw = x.permute(0, 1, 4, 2, 3).contiguous()
    assert torch.equal(net(chw), net(x))
    assert torch.equal(net(chw.float() / 255.0), net(x.float() / 255.0))
    scaled = chw.float() / 255.0
    assert scaled.flatten(1, 2).data_ptr() == scaled.data_ptr()


def test_make_replay_stores_rgb_stacks_channel_first():
    from dqnlib.carracing import make_carracing
    from dqnlib.config import DQNConfig
    from dqnlib.train import make_replay

    cfg = DQNConfig(buffer_size=100, learning_starts=50)
    rgb = make_replay(make_carracing(grayscale=False, frame_stack=2), cfg, torch.device("cpu"))
    gray = make_replay(make_carracing(frame_stack=2), cfg, torch.device("cpu"))
    assert rgb.channels_first and rgb.stored_shape == (3, 84, 84)
    assert rgb.obs_shape == (2, 84, 84, 3)  # add takes the env's stacks
    assert not gray.channels_first and gray.stored_shape == (84, 84)


def test_build_qnet_picks_conv_or_mlp():
    assert isinstance(build_qnet((4,), 2, (), (8,), False), MLPQNet)
    assert isinstance(build_qnet((4, 84, 84), 5, ((8, 8, 4),), (16,), True), ConvQNet)
    assert isinstance(build_qnet((2, 12, 12, 3), 5, ((8, 3, 2),), (16,), False), ConvQNet)
    flat = build_qnet((2, 3), 2, (), (8,), False)  # a 2-D vector observation is flattened
    assert isinstance(flat, MLPQNet)
    assert flat(torch.zeros(1, 2, 3)).shape == (1, 2)
    agent = DQNAgent((4, 84, 84), 5, preset("dueling", hidden=(16,)), device="cpu")
    assert isinstance(agent.online, ConvQNet) and isinstance(agent.online.head, DuelingHead)


IMPORT_PROBE = """
import json, sys, time
net = []
sys.addaudithook(lambda e, a: net.append(e) if e in {
    "socket.connect", "socket.getaddrinfo", "socket.gethostbyname", "socket.gethostbyaddr",
    "socket.sendto", "urllib.Request"} else None)
t = time.perf_counter()
import dqnlib, dqnlib.train, dqnlib.carracing, dqnlib.evaluate, dqnlib.runs, dqnlib.__main__
dt = time.perf_counter() - t
print(json.dumps({"seconds": dt, "network": net,
                  "pygame": sorted(m for m in sys.modules if m.startswith("pygame"))}))
"""


def test_import_is_quiet():
    out = subprocess.run(
        [sys.executable, "-c", IMPORT_PROBE], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout.strip().splitlines()[-1])
    print(f"import dqnlib (+ train, carracing, CLI) took {report['seconds']:.2f} s")
    assert report["network"] == []  # no connection, no DNS lookup
    assert "pygame.display" not in report["pygame"]  # no window system touched on import


@pytest.mark.parametrize(
    "c_in, c_out, k, s, hw, input_grad",
    [
        (4, 16, 8, 4, 84, False),
        (3, 5, 4, 2, 20, True),
        (2, 3, 3, 2, 10, True),
        (4, 8, 5, 3, 23, True),
    ],
)
def test_strided_conv_gradients_equal_torchs_conv(c_in, c_out, k, s, hw, input_grad):
    # (H - k) % s is 0, 0, 1, 0: in the third case the last input row never meets the kernel
    # (the crop of _StridedConvFn); the first is the campaign's first layer.
    torch.manual_seed(0)
    ref = torch.nn.Conv2d(c_in, c_out, k, s).double()
    fast = kernels.StridedConv2d(c_in, c_out, k, s).double()
    fast.load_state_dict(ref.state_dict())
    assert fast.fast and fast._ok
    x = torch.randn(3, c_in, hw, hw, dtype=torch.float64, requires_grad=input_grad)
    x2 = x.detach().clone().requires_grad_(input_grad)
    w_out = torch.randn_like(ref(x))  # an arbitrary upstream gradient
    (ref(x) * w_out).sum().backward()
    (fast(x2) * w_out).sum().backward()
    torch.testing.assert_close(fast.weight.grad, ref.weight.grad)
    torch.testing.assert_close(fast.bias.grad, ref.bias.grad)
    if input_grad:
        torch.testing.assert_close(x2.grad, x.grad)
    # and the custom backward is the one that ran (a stock conv gives the same numbers)
    assert fast(x2).grad_fn.name().endswith("_StridedConvFnBackward")
    if hw <= 23 and c_in * c_out * k * k <= 200:  # numerical differentiation as well, small only
        w = fast.weight.detach().clone().requires_grad_()
        assert torch.autograd.gradcheck(
            lambda w: kernels._StridedConvFn.apply(x.detach(), w, None, s), (w,)
        )


def test_a_stock_kernel_checkpoint_resumes_on_fast_kernels_with_the_same_step(monkeypatch):
    monkeypatch.setattr(kernels, "FAST_KERNELS", False)
    stock = _linear_agent(double=True, loss="huber")
    stock.update(UPDATE_BATCH)
    state = stock.state_dict()
    monkeypatch.setattr(kernels, "FAST_KERNELS", True)
    fast = _linear_agent(double=True, loss="huber")
    fast.load_state_dict(state)
    assert fast.optimizer.param_groups[0]["fused"] is True
    assert stock.optimizer.param_groups[0]["fused"] is None
    stock.update(UPDATE_BATCH)
    fast.update(UPDATE_BATCH)
    for a, b in zip(stock.online.parameters(), fast.online.parameters(), strict=True):
        torch.testing.assert_close(a, b, rtol=1e-6, atol=1e-7)


def test_bf16_autocast_updates_with_the_fast_conv_in_place():
    cfg = DQNConfig(conv=((4, 4, 2),), hidden=(8,), bf16=True, batch_size=4, learning_starts=4)
    agent = DQNAgent((2, 12, 12), 3, cfg, device="cpu")
    assert isinstance(agent.online.trunk[0], kernels.StridedConv2d)
    obs = torch.randint(0, 255, (4, 2, 12, 12), dtype=torch.uint8)
    batch = Batch(obs, torch.tensor([0, 1, 2, 0]), torch.ones(4), obs.clone(), torch.zeros(4))
    assert math.isfinite(agent.update(batch))


@pytest.mark.parametrize("double", [False, True])
def test_double_update_scales_next_obs_once_with_the_same_loss(double):
    """Double DQN feeds next_obs to both nets and scales its pixels once: the loss must be bit
    for bit the one of each net scaling its own uint8 input (the nets' own forward)."""
    from dqnlib.agent import td_target

    cfg = DQNConfig(conv=((4, 4, 2),), hidden=(8,), batch_size=4, double=double, gamma=0.9)
    agent = DQNAgent((2, 12, 12), 3, cfg, device="cpu")
    g = torch.Generator().manual_seed(3)
    obs, nxt = (torch.randint(0, 256, (4, 2, 12, 12), dtype=torch.uint8, generator=g)
                for _ in range(2))  # fmt: skip
    batch = Batch(obs, torch.tensor([0, 1, 2, 0]), torch.tensor([1.0, 0.0, -1.0, 2.0]), nxt,
                  torch.tensor([0.0, 0.0, 1.0, 0.0]))  # fmt: skip
    with torch.no_grad():  # before the step: the nets on the raw uint8 batch
        q = agent.online(obs).gather(1, batch.actions.view(-1, 1)).squeeze(1)
        online_next = agent.online(nxt) if double else None
        y = td_target(batch.rewards, batch.terminated, agent.target(nxt), 0.9, online_next)
        expected = torch.nn.functional.smooth_l1_loss(q, y).item()
    assert agent.update(batch) == expected


def test_an_mlp_is_not_given_scaled_pixels():
    cfg = DQNConfig(hidden=(4,), batch_size=2, double=True)
    agent = DQNAgent((3,), 2, cfg, device="cpu")
    seen = []
    agent.target.register_forward_pre_hook(lambda _m, args: seen.append(args[0].dtype))
    x = torch.tensor([[1, 2, 3], [4, 5, 6]], dtype=torch.uint8)
    agent.update(Batch(x, torch.tensor([0, 1]), torch.zeros(2), x, torch.zeros(2)))
    assert seen == [torch.uint8]  # the MLP's own float() sees the raw values, as before


def test_a_conv_trunk_that_does_not_fit_the_frame_is_a_clear_error():
    # 12 -> (12 - 3) // 2 + 1 = 5 -> 5 - 3 + 1 = 3: a third layer's 5x5 kernel does not fit
    ConvQNet((2, 12, 12), 3, conv=((4, 3, 2), (8, 3, 1)), hidden=(8,))
    with pytest.raises(ValueError, match=r"does not fit 12x12 observations"):
        ConvQNet((2, 12, 12), 3, conv=((4, 3, 2), (8, 3, 1), (8, 5, 1)), hidden=(8,))


def test_greedy_policy_defaults_to_the_device_of_its_nets_weights():
    """Without a device, GreedyPolicy feeds its inputs to where the net's weights are (a CUDA
    net gets CUDA inputs on Colab; here the 'meta' device stands in for one), never to a fixed
    'cpu'; a given device wins. On CPU its greedy action is the argmax of the net's Q-values."""
    from dqnlib.runs import GreedyPolicy

    net = torch.nn.Linear(3, 2)
    assert GreedyPolicy(net.to("meta"), 2).device == torch.device("meta")
    assert GreedyPolicy(net, 2, "cpu").device == torch.device("cpu")
    cpu = torch.nn.Linear(3, 2)
    with torch.no_grad():
        cpu.weight.copy_(torch.tensor([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))
        cpu.bias.zero_()
    policy = GreedyPolicy(cpu, 2)
    assert policy.device == torch.device("cpu")
    assert policy(np.array([0.2, 0.9, 5.0], dtype=np.float32)) == 1  # Q = (0.2, 0.9)
