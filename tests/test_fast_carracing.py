"""FastCarRacing must be pixel-identical to stock Gymnasium CarRacing-v3.

Stock and fast envs are stepped side by side with the same seeds and action sequences;
every observation (including the reset one) must be byte-identical and rewards,
terminated, truncated and info must be equal.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from gymnasium.envs.box2d.car_racing import CarRacing
from gymnasium.wrappers import TimeLimit

try:
    from dqnlib import fast_carracing as fcr
except ImportError:  # repo root not on sys.path (package not installed)
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from dqnlib import fast_carracing as fcr


def _random_actions(n: int, seed: int, continuous: bool) -> list:
    rng = np.random.default_rng(seed)
    if continuous:
        steer = rng.uniform(-1.0, 1.0, size=n)
        gas = rng.uniform(0.0, 1.0, size=n)
        brake = rng.uniform(0.0, 1.0, size=n) * (rng.random(size=n) < 0.15)
        return [np.array(a, dtype=np.float32) for a in zip(steer, gas, brake, strict=True)]
    # Mostly gas so that the car actually drives (onto the grass, too).
    return [int(a) for a in rng.choice(5, size=n, p=[0.15, 0.2, 0.2, 0.35, 0.1])]


def _assert_same_step(ref, got, where: str) -> None:
    obs_r, rew_r, term_r, trunc_r, info_r = ref
    obs_g, rew_g, term_g, trunc_g, info_g = got
    assert obs_r.shape == obs_g.shape == (96, 96, 3), where
    assert obs_r.dtype == obs_g.dtype == np.uint8, where
    if not np.array_equal(obs_r, obs_g):
        n_diff = int(np.count_nonzero((obs_r != obs_g).any(axis=-1)))
        pytest.fail(f"observation differs at {where} ({n_diff} pixels)")
    assert rew_r == rew_g, where
    assert term_r == term_g, where
    assert trunc_r == trunc_g, where
    assert info_r == info_g, where


def _run_side_by_side(stock, fast, seed, actions, options=None, render_every=0, tag=""):
    """Reset both envs and step them with ``actions``; returns (steps, last stock step)."""
    obs_r, info_r = stock.reset(seed=seed, options=options)
    obs_g, info_g = fast.reset(seed=seed, options=options)
    assert np.array_equal(obs_r, obs_g), f"{tag} reset observation differs"
    assert info_r == info_g
    last = None
    for t, a in enumerate(actions):
        last = stock.step(a)
        _assert_same_step(last, fast.step(a), f"{tag} step {t}")
        if render_every and t % render_every == 0:
            frame_r, frame_g = stock.render(), fast.render()
            assert frame_r.shape == (400, 600, 3)
            assert np.array_equal(frame_r, frame_g), f"{tag} rgb_array frame differs at {t}"
        if last[2] or last[3]:
            return t + 1, last
    return len(actions), last


@pytest.fixture
def envs(request):
    kwargs = request.param
    stock, fast = CarRacing(**kwargs), fcr.FastCarRacing(**kwargs)
    assert fast._fast_enabled, fcr.fast_path_status()
    yield stock, fast
    stock.close()
    fast.close()


@pytest.mark.parametrize(
    ("envs", "seed"),
    [
        ({"continuous": False, "domain_randomize": False}, 0),
        ({"continuous": True, "domain_randomize": False}, 1),
        ({"continuous": False, "domain_randomize": True}, 2),
        ({"continuous": True, "domain_randomize": True}, 3),
    ],
    indirect=["envs"],
    ids=["discrete", "continuous", "discrete-randomized", "continuous-randomized"],
)
def test_identical_random_episode(envs, seed):
    stock, fast = envs
    actions = _random_actions(300, seed=100 + seed, continuous=stock.continuous)
    _run_side_by_side(stock, fast, seed, actions, tag=f"seed {seed}")


@pytest.mark.parametrize(
    "envs", [{"continuous": False, "domain_randomize": True}], indirect=True, ids=["randomized"]
)
def test_reset_mid_episode_invalidates_caches(envs):
    """Several episodes on the same env objects: new track, new colours, or same colours."""
    stock, fast = envs
    actions = _random_actions(150, seed=7, continuous=False)
    _run_side_by_side(stock, fast, 4, actions, tag="episode 1")
    _run_side_by_side(stock, fast, 5, actions[:100], options={"randomize": False}, tag="ep 2")
    _run_side_by_side(stock, fast, None, actions[:80], tag="episode 3 (unseeded reset)")


@pytest.mark.parametrize("envs", [{"continuous": True}], indirect=True, ids=["continuous"])
def test_off_track_termination(envs):
    """Straight at half gas: off the road, across the grass, past the playfield edge."""
    stock, fast = envs
    actions = [np.array([0.0, 0.5, 0.0], dtype=np.float32)] * 400
    steps, last = _run_side_by_side(stock, fast, 0, actions, tag="off-track")
    assert last[2], "expected the car to leave the playfield within 400 steps"
    assert last[1] == -100
    assert last[4] == {"lap_finished": False}
    assert steps < 400


@pytest.mark.parametrize(
    "envs", [{"continuous": True, "render_mode": "rgb_array"}], indirect=True, ids=["rgb_array"]
)
def test_rgb_array_render_identical(envs):
    """Video frames (600x400, with skid particles) also match."""
    stock, fast = envs
    rng = np.random.default_rng(11)
    actions = [np.array([rng.choice([-1.0, 1.0]), 1.0, 0.0], dtype=np.float32) for _ in range(60)]
    _run_side_by_side(stock, fast, 6, actions, render_every=6, tag="rgb_array")
    assert len(fast.car.particles) > 0  # the frames above included particles


def test_make_env_time_limit_matches_stock():
    fast = fcr.make_car_racing_env(continuous=False, max_episode_steps=5)
    stock = TimeLimit(CarRacing(continuous=False), max_episode_steps=5)
    assert isinstance(fast, TimeLimit)
    assert type(fast.unwrapped) is fcr.FastCarRacing
    actions = _random_actions(10, seed=3, continuous=False)
    steps, last = _run_side_by_side(stock, fast, 9, actions, tag="time limit")
    assert steps == 5
    assert last[3] and not last[2]
    fast.close()
    stock.close()


def test_make_env_options():
    env = fcr.make_car_racing_env(
        render_mode="rgb_array",
        lap_complete_percent=0.5,
        domain_randomize=True,
        continuous=False,
    )
    assert env.spec is None or env.spec.max_episode_steps in (None, 1000)
    assert env._max_episode_steps == 1000
    raw = env.unwrapped
    assert type(raw) is fcr.FastCarRacing
    assert raw.render_mode == "rgb_array"
    assert raw.lap_complete_percent == 0.5
    assert raw.domain_randomize and not raw.continuous
    env.close()

    raw = fcr.make_car_racing_env(max_episode_steps=None)
    assert type(raw) is fcr.FastCarRacing and raw.continuous
    stock = fcr.make_car_racing_env(fast=False, max_episode_steps=None)
    assert type(stock) is fcr.DeferredCarRacing  # the stock renderer, able to defer a render
    assert stock._render.__func__ is fcr.DeferredRender._render


@pytest.fixture
def wrong_expected_hash(monkeypatch):
    monkeypatch.setattr(fcr, "EXPECTED_STOCK_SOURCE_SHA256", "0" * 64)
    fcr.fast_path_status(refresh=True)
    yield
    monkeypatch.undo()
    assert fcr.fast_path_status(refresh=True)[0]


def test_guard_falls_back_to_stock(wrong_expected_hash):
    ok, reason = fcr.fast_path_status()
    assert not ok and "differs" in reason
    with pytest.warns(UserWarning, match="falls back to the stock CarRacing"):
        env = fcr.make_car_racing_env(continuous=False)
    assert type(env.unwrapped) is fcr.DeferredCarRacing
    assert isinstance(env, TimeLimit)
    env.close()
    # A directly constructed FastCarRacing warns and renders with the stock code.
    with pytest.warns(UserWarning, match="stock CarRacing rendering"):
        fast = fcr.FastCarRacing(continuous=False)
    assert not fast._fast_enabled
    stock = CarRacing(continuous=False)
    _run_side_by_side(stock, fast, 0, _random_actions(5, 0, False), tag="fallback")


def test_guard_passes_and_hash_is_current():
    assert fcr.stock_source_sha256() == fcr.EXPECTED_STOCK_SOURCE_SHA256
    assert fcr.fast_path_status(refresh=True) == (True, "ok")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = fcr.make_car_racing_env()
    assert type(env.unwrapped) is fcr.FastCarRacing
    env.close()


def test_internal_checks():
    assert fcr._rotation_matches_pygame()
    assert fcr._panel_hidden_rows() == 100  # 5 * WINDOW_H / 40
