"""Rendering only the frames the agent sees changes nothing it sees.

Reference: ``make_carracing(fast=False, render_skip=False)``, the stock renderer drawing every
frame. Against it, per decision: the fast renderer with skipping (the default) and the stock
renderer with skipping, with ``np.array_equal`` on every observation and equality of rewards,
terminated, truncated and ``info["frames"]``.
"""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.envs.box2d.car_racing import PLAYFIELD

from dqnlib.carracing import make_carracing
from dqnlib.wrappers import ActionRepeat


def _repeat_of(env) -> ActionRepeat:
    while not isinstance(env, ActionRepeat):
        env = env.env
    return env


def _side_by_side(
    kw: dict, seeds: list[int], actions: list[int], variants=None, after_reset=None
) -> list[tuple]:
    """Play ``actions`` (resetting with the next seed at each episode end) in the reference
    and each variant; return the reference's (terminated, truncated, frames) per decision."""
    variants = variants or [{"fast": True}, {"fast": False}]
    ref = make_carracing(**kw, fast=False, render_skip=False)
    others = [make_carracing(**kw, **v, render_skip=True) for v in variants]
    assert not _repeat_of(ref).skips_render
    assert all(_repeat_of(e).skips_render for e in others)
    ends = []
    seeds = list(seeds)
    seed = seeds.pop(0)
    o_ref, _ = ref.reset(seed=seed)
    for e in others:
        assert np.array_equal(e.reset(seed=seed)[0], o_ref)
    for e in [ref, *others]:
        if after_reset is not None:
            after_reset(e.unwrapped)
    for t, a in enumerate(actions):
        r = ref.step(a)
        for v, e in zip(variants, others, strict=True):
            got = e.step(a)
            where = f"{kw} {v} decision {t}"
            assert np.array_equal(got[0], r[0]), where
            assert got[1:4] == r[1:4], where
            assert got[4].get("frames") == r[4]["frames"], where
        ends.append((r[2], r[3], r[4]["frames"]))
        if r[2] or r[3]:
            if not seeds:
                break
            seed = seeds.pop(0)
            o_ref, _ = ref.reset(seed=seed)
            for e in others:
                assert np.array_equal(e.reset(seed=seed)[0], o_ref)
    for e in [ref, *others]:
        e.close()
    return ends


@pytest.mark.parametrize(
    "kw",
    [
        {"action_repeat": 4},
        {"action_repeat": 3, "randomize": True},
        {"action_repeat": 1, "continuous": True, "action_set": "smooth7"},
        {"action_repeat": 4, "continuous": True, "randomize": True, "frame_stack": 2},
    ],
    ids=["discrete-K4", "discrete-random-K3", "continuous-K1", "continuous-random-K4"],
)
def test_random_driving_with_time_limit_inside_a_repeat(kw):
    """Random actions; a 37-frame limit ends episodes inside a repeat of 3 or 4 (37 = 9*4+1 =
    12*3+1), and the next episode starts from a reset with another seed."""
    rng = np.random.default_rng(len(str(kw)))
    n = make_carracing(**kw, fast=True).action_space.n
    decisions = 3 * 37 // kw["action_repeat"] + 5
    actions = list(rng.integers(0, n, decisions))
    ends = _side_by_side({**kw, "max_episode_steps": 37}, [3, 11, 12], actions)
    truncated = [e for e in ends if e[1]]
    assert len(truncated) >= 2
    if kw["action_repeat"] > 1:
        assert all(e[2] == 1 for e in truncated)  # the limit fell on the repeat's first frame


def _to_the_edge(car_racing) -> None:
    """Move the car (hull and wheels alike) to 3 m inside the playfield's east edge."""
    car = car_racing.car
    dx = PLAYFIELD - 3 - car.hull.position[0]
    for body in [car.hull, *car.wheels]:
        body.position = (body.position[0] + dx, body.position[1])


def test_leaving_the_playfield_inside_a_repeat():
    """Full gas near the edge: out of the playfield (-100, terminated) on the first frame of a
    repeat of 3 (measured: decision 27), so its two hidden frames never run."""
    kw = {"continuous": True, "action_set": "basic5", "action_repeat": 3}
    ends = _side_by_side(kw, [0], [3] * 60, after_reset=_to_the_edge)  # 3: full gas
    assert ends[-1] == (True, False, 1) and len(ends) == 28


def test_full_1000_frame_episode_and_grayscale_off():
    """The stock limit (1000 frames, 1000 % 3 == 1: the last decision has one frame), RGB
    observations; the fast renderer with and without skipping."""
    kw = {"action_repeat": 3, "grayscale": False, "resize": None}
    rng = np.random.default_rng(7)
    actions = list(rng.choice(5, 334, p=[0.1, 0.15, 0.15, 0.5, 0.1]))
    ref = make_carracing(**kw, fast=True, render_skip=False)
    skip = make_carracing(**kw)
    assert _repeat_of(skip).skips_render and not _repeat_of(ref).skips_render
    assert np.array_equal(ref.reset(seed=21)[0], skip.reset(seed=21)[0])
    for t, a in enumerate(actions):
        r, s = ref.step(a), skip.step(a)
        assert np.array_equal(r[0], s[0]) and r[1:4] == s[1:4], t
        if r[2] or r[3]:
            break
    assert r[3] and r[4]["frames"] == 1 and t == 333


def test_videos_get_every_frame():
    """With a render mode set, nothing is deferred (a recorder reads every frame)."""
    env = make_carracing(render_mode="rgb_array")
    assert not _repeat_of(env).skips_render
    env.reset(seed=0)
    assert env.render().shape == (400, 600, 3)
    env.close()
