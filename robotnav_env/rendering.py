"""Offscreen drawing of :class:`robotnav_env.RobotNavEnv` frames with OpenCV (no display).

Frames are ``H x W x 3`` uint8 RGB arrays, north-up: pixel row 0 is the top (``y = height``)
of the world, pixel column 0 its left edge (``x = 0``). Imported lazily by the env's render
methods so that ``import robotnav_env`` stays fast.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from .params import ROBOT_RADIUS

FLOOR = (245, 245, 240)
OBSTACLE = (90, 90, 95)
BORDER = (20, 20, 20)
GOAL = (40, 170, 60)
ROBOT = (30, 90, 220)
HEADING = (255, 255, 255)
MAP_OCCUPIED = (230, 120, 30)
MAP_WINDOW = (230, 120, 30)

_SHIFT = 4  # sub-pixel bits for cv2 drawing
_ONE = 1 << _SHIFT


def scale(env) -> float:
    """Pixels per metre."""
    w, h = env.world_size
    return env.render_size / max(w, h)


def frame_shape(env) -> tuple[int, int]:
    """``(rows, cols)`` of a frame."""
    w, h = env.world_size
    s = scale(env)
    return (max(1, int(round(h * s))), max(1, int(round(w * s))))


def to_px(env, x: float, y: float) -> tuple[int, int]:
    """World ``(x, y)`` in metres to fixed-point pixel ``(col, row)`` (``_SHIFT`` bits)."""
    s = scale(env) * _ONE
    h = env.world_size[1]
    return (int(round(x * s)), int(round((h - y) * s)))


def _len_px(env, metres: float) -> int:
    return max(1, int(round(metres * scale(env) * _ONE)))


def draw_background(env) -> np.ndarray:
    rows, cols = frame_shape(env)
    frame = np.empty((rows, cols, 3), dtype=np.uint8)
    frame[:] = FLOOR
    for obs in env.scenario.obstacles:
        if hasattr(obs, "radius"):
            cv2.circle(
                frame,
                to_px(env, obs.cx, obs.cy),
                _len_px(env, obs.radius),
                OBSTACLE,
                -1,
                cv2.LINE_AA,
                _SHIFT,
            )
        else:
            x0, y0, x1, y1 = obs.bounds
            pts = np.array(
                [to_px(env, x0, y0), to_px(env, x1, y0), to_px(env, x1, y1), to_px(env, x0, y1)],
                dtype=np.int32,
            )
            cv2.fillPoly(frame, [pts], OBSTACLE, cv2.LINE_AA, _SHIFT)
    border = max(2, int(round(0.04 * scale(env))))
    cv2.rectangle(frame, (0, 0), (cols - 1, rows - 1), BORDER, border)
    return frame


def draw_goal(env, frame: np.ndarray, goal, color=GOAL) -> None:
    centre = to_px(env, goal[0], goal[1])
    r = _len_px(env, env.goal_radius)
    cv2.circle(frame, centre, r, color, -1, cv2.LINE_AA, _SHIFT)
    cv2.circle(frame, centre, max(_ONE, r // 4), (255, 255, 255), -1, cv2.LINE_AA, _SHIFT)


def draw_robot(env, frame: np.ndarray, pose, color=ROBOT, filled: bool = True) -> None:
    x, y, th = pose[0], pose[1], pose[2]
    centre = to_px(env, x, y)
    r = _len_px(env, ROBOT_RADIUS)
    thick = max(1, int(round(0.03 * scale(env))))
    if filled:
        cv2.circle(frame, centre, r, color, -1, cv2.LINE_AA, _SHIFT)
        line_color = HEADING
    else:
        cv2.circle(frame, centre, r, color, thick, cv2.LINE_AA, _SHIFT)
        line_color = color
    tip = to_px(env, x + ROBOT_RADIUS * math.cos(th), y + ROBOT_RADIUS * math.sin(th))
    cv2.line(frame, centre, tip, line_color, thick, cv2.LINE_AA, _SHIFT)


def draw_local_map(env, frame: np.ndarray) -> None:
    """Shade the occupied cells of the robot's local map and outline the window."""
    x, y, th = env.pose
    n, res = env.map_size, env.map_resolution
    c = n // 2
    if getattr(env, "frame", "world") == "robot":
        _draw_robot_frame_map(env, frame, x, y, th, env.local_map_robot(), n, res, c)
        return
    grid = env.local_map()
    overlay = frame.copy()
    rows, cols = np.nonzero(grid > 0.5)
    for i, j in zip(rows.tolist(), cols.tolist(), strict=True):
        cx, cy = x + (j - c) * res, y - (i - c) * res
        p0 = to_px(env, cx - 0.5 * res, cy + 0.5 * res)
        p1 = to_px(env, cx + 0.5 * res, cy - 0.5 * res)
        cv2.rectangle(overlay, p0, p1, MAP_OCCUPIED, -1, cv2.LINE_8, _SHIFT)
    cv2.addWeighted(overlay, 0.45, frame, 0.55, 0.0, dst=frame)
    half = (c + 0.5) * res
    p0 = to_px(env, x - half, y + half)
    p1 = to_px(env, x + half, y - half)
    cv2.rectangle(frame, p0, p1, MAP_WINDOW, 1, cv2.LINE_AA, _SHIFT)


def _draw_robot_frame_map(env, frame, x, y, th, grid, n, res, c) -> None:
    cs, sn = math.cos(th), math.sin(th)

    def corner(ahead, right):
        return to_px(env, x + ahead * cs + right * sn, y + ahead * sn - right * cs)

    overlay = frame.copy()
    h = 0.5 * res
    for i, j in zip(*np.nonzero(grid > 0.5), strict=True):
        a, r = (c - i) * res, (j - c) * res
        pts = [corner(a + da, r + dr) for da, dr in ((h, -h), (h, h), (-h, h), (-h, -h))]
        cv2.fillPoly(overlay, [np.array(pts, dtype=np.int32)], MAP_OCCUPIED, cv2.LINE_8, _SHIFT)
    cv2.addWeighted(overlay, 0.45, frame, 0.55, 0.0, dst=frame)
    half = (c + 0.5) * res
    box = [
        corner(da, dr) for da, dr in ((half, -half), (half, half), (-half, half), (-half, -half))
    ]
    cv2.polylines(frame, [np.array(box, dtype=np.int32)], True, MAP_WINDOW, 1, cv2.LINE_AA, _SHIFT)


def draw_trajectory(env, frame, poses, color, thickness, goal, show_robot) -> np.ndarray:
    pts = np.asarray(poses, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3) or len(pts) == 0:
        raise ValueError(f"poses must be a non-empty sequence of (x, y[, theta]), got {poses!r}")
    color = tuple(int(c) for c in color)
    if goal is not None:
        draw_goal(env, frame, goal, color=color)
    px = np.array([to_px(env, p[0], p[1]) for p in pts], dtype=np.int32)
    if len(px) > 1:
        cv2.polylines(frame, [px], False, color, int(thickness), cv2.LINE_AA, _SHIFT)
    r = _len_px(env, 0.5 * ROBOT_RADIUS)
    cv2.circle(frame, tuple(px[0].tolist()), r, color, max(1, int(thickness)), cv2.LINE_AA, _SHIFT)
    if show_robot and pts.shape[1] == 3:
        draw_robot(env, frame, pts[-1], color=color, filled=False)
    return frame
