"""A faster, pixel-identical drop-in for Gymnasium's ``CarRacing`` (v3).

Stock ``CarRacing`` spends almost all of its step time rendering: ``_render_road``
rotates, translates and culls some 700 polygons (background, 400 grass patches,
~300 road tiles and their red/white borders) one vertex at a time in Python
(``pygame.math.Vector2(...).rotate_rad`` plus list comprehensions), and ``_render``
loads a TrueType font from disk and rasterises the score text on every frame.

:class:`FastCarRacing` keeps the exact same drawing pipeline and only changes how
the inputs to pygame are computed:

* the polygon vertices of the episode (background + grass + road + borders) are
  stacked once per episode into numpy arrays, and every frame transforms all of
  them with one vectorised ``(c*x - s*y) * zoom + tx`` -- the same float64
  operations in the same order as ``Vector2.rotate_rad`` followed by the stock
  zoom/translate, with ``(c, s)`` taken from pygame itself so that pygame's
  special-casing of multiples of 90 degrees and its angle normalisation are
  reproduced bit for bit;
* the culling rule (any vertex inside the screen grown by ``MAX_SHAPE_DIM``) is
  evaluated on the whole array at once; the surviving polygons are drawn with the
  same ``gfxdraw.aapolygon`` + ``gfxdraw.filled_polygon`` calls, in the same order,
  with the same float coordinates and the same colour objects;
* draw calls that provably change no visible pixel are left out: polygons lying
  entirely outside the window (the stock margin is ~380 px, so about half of the
  culled-in polygons are off screen), and polygons lying entirely in the canvas rows
  that the opaque indicator panel paints over after the flip;
* when the playfield square contains the whole window (always, except during the
  first-second zoom-in and near the playfield edge), its aapolygon touches no pixel
  and its filled_polygon sets every pixel to one value, so it is replaced by a
  ``Surface.fill`` with exactly that value (found by letting gfxdraw draw it once on
  a scratch surface of the same format);
* the 1000x800 canvas and the flipped surface are reused across frames instead of
  being allocated each frame; the vertical flip is a numpy copy between them (rows
  that end up under the indicator panel are skipped);
* the score font is loaded once per env and the rendered score text is cached by
  its string (it changes only every few frames).

Everything else (car drawing, indicators, ``smoothscale``, the ``surfarray``
conversion, physics, rewards) is the stock code. The observations are byte-identical
to stock ``CarRacing`` (see ``tests/test_fast_carracing.py``); so are the
``render_mode="rgb_array"`` frames. ``"human"`` mode runs the stock ``_render`` (with
the vectorised road drawing).

Because this relies on the internals of the installed Gymnasium, a guard compares
a sha256 of the source of the stock methods this module reimplements or depends
on with the hash it was written against and checks at runtime that the numpy
rotation matches pygame's bit for bit (it also measures, by drawing it, how many
bottom rows the indicator panel covers). If a check fails, :func:`make_car_racing_env`
warns and returns the stock env instead (and a directly constructed
:class:`FastCarRacing` warns and renders with the stock code). The tests compare
against the stock env directly, so a pygame upgrade that changed rasterisation
would show up there.

Only the module imports gymnasium, numpy, pygame (via gymnasium) and the stdlib.

>>> env = make_car_racing_env(continuous=False)
>>> obs, info = env.reset(seed=0)
>>> obs.shape, obs.dtype
((96, 96, 3), dtype('uint8'))
>>> obs, reward, terminated, truncated, info = env.step(3)
>>> env.close()
"""

from __future__ import annotations

import hashlib
import inspect
import warnings

import gymnasium as gym
import numpy as np
from gymnasium.envs.box2d import car_racing as _cr
from gymnasium.envs.box2d.car_racing import CarRacing
from gymnasium.wrappers import TimeLimit

pygame = _cr.pygame
gfxdraw = _cr.gfxdraw

__all__ = [
    "FastCarRacing",
    "DeferredCarRacing",
    "DeferredRender",
    "make_car_racing_env",
    "fast_path_status",
    "stock_source_sha256",
    "EXPECTED_STOCK_SOURCE_SHA256",
    "GUARDED_METHODS",
]

#: Stock ``CarRacing`` methods whose source this module reimplements or relies on:
#: ``reset``/``_create_track`` build ``road_poly`` (cached per episode) and
#: ``_render_indicators`` paints the opaque bottom panel that hides canvas rows.
GUARDED_METHODS = (
    "_render",
    "_render_road",
    "_draw_colored_polygon",
    "_render_indicators",
    "reset",
    "_create_track",
)

#: sha256 of the guarded stock sources this module was written against.
EXPECTED_STOCK_SOURCE_SHA256 = "257d76959cf0cbd8ba1172ab0c238983e1bec2bc88943fc31e0e4576e9930f6a"

#: Gymnasium version the hash was taken from (informational, used in messages).
WRITTEN_AGAINST_GYMNASIUM = "1.4.0"

_WINDOW_W = _cr.WINDOW_W
_WINDOW_H = _cr.WINDOW_H
_SCALE = _cr.SCALE
_ZOOM = _cr.ZOOM
_MAX_SHAPE_DIM = _cr.MAX_SHAPE_DIM
_STATE_W, _STATE_H = _cr.STATE_W, _cr.STATE_H
_VIDEO_W, _VIDEO_H = _cr.VIDEO_W, _cr.VIDEO_H

# Culling box, computed exactly as the stock comparison chain does.
_X_LO, _X_HI = -_MAX_SHAPE_DIM, _WINDOW_W + _MAX_SHAPE_DIM
_Y_LO, _Y_HI = -_MAX_SHAPE_DIM, _WINDOW_H + _MAX_SHAPE_DIM


def _static_background_vertices() -> list[list[tuple[float, float]]]:
    """The playfield and grass polygons, built with the stock (Python float) arithmetic."""
    bounds = _cr.PLAYFIELD
    field = [(bounds, bounds), (bounds, -bounds), (-bounds, -bounds), (-bounds, bounds)]
    g = _cr.GRASS_DIM
    corners = ((g, 0), (0, 0), (0, g), (g, g))  # of each grass patch, in the stock order
    grass = [
        [(g * x + dx, g * y + dy) for dx, dy in corners]
        for x in range(-20, 20, 2)
        for y in range(-20, 20, 2)
    ]
    return [field, *grass]


_BACKGROUND = np.array(_static_background_vertices(), dtype=np.float64)  # (401, 4, 2)
_N_GRASS = _BACKGROUND.shape[0] - 1


def stock_source_sha256() -> str:
    """sha256 (hex) of the source of the guarded methods of the installed ``CarRacing``."""
    h = hashlib.sha256()
    for name in GUARDED_METHODS:
        h.update(name.encode())
        h.update(b"\0")
        h.update(inspect.getsource(getattr(CarRacing, name)).encode())
        h.update(b"\0")
    return h.hexdigest()


def _rotation_matches_pygame(n: int = 512) -> bool:
    """Check that the vectorised rotation reproduces ``Vector2.rotate_rad`` bit for bit."""
    rng = np.random.default_rng(12345)
    special = [0.0, 1e-9, -1e-9, np.pi / 2, -np.pi / 2, np.pi, 1.5 * np.pi, 2 * np.pi, 7.0]
    angles = [*special, *rng.uniform(-50.0, 50.0, size=n - len(special)).tolist()]
    pts = rng.uniform(-6000.0, 6000.0, size=(n, 2))
    for angle, (x, y) in zip(angles, pts.tolist(), strict=True):
        c, s = pygame.math.Vector2(1.0, 0.0).rotate_rad(angle)
        xs, ys = np.array([x]), np.array([y])
        rx = (c * xs - s * ys)[0]
        ry = (s * xs + c * ys)[0]
        ref = pygame.math.Vector2((x, y)).rotate_rad(angle)
        if rx != ref[0] or ry != ref[1]:
            return False
    return True


def _panel_hidden_rows() -> int:
    """Number of bottom window rows that the indicator panel overwrites completely.

    Stock ``_render_indicators`` starts by painting an opaque black rectangle over the
    bottom ``5 * H / 40`` rows of the (flipped) window; whatever the road/car drawing put
    there is invisible. This draws that exact call on a white scratch surface and counts
    the bottom rows that came out entirely black.
    """
    w, h_px = _WINDOW_W, _WINDOW_H
    h = h_px / 40.0
    scratch = pygame.Surface((w, h_px))
    scratch.fill((255, 255, 255))
    polygon = [(w, h_px), (w, h_px - 5 * h), (0, h_px - 5 * h), (0, h_px)]
    pygame.draw.polygon(scratch, color=(0, 0, 0), points=polygon)
    black = scratch.map_rgb((0, 0, 0))
    rows = pygame.surfarray.pixels2d(scratch)
    full = (rows == black).all(axis=0)[::-1]  # per row, bottom row first
    del rows
    n = int(np.argmin(full)) if not full.all() else h_px
    return max(0, min(n, h_px))


_STATUS: tuple[bool, str] | None = None
_HIDDEN_ROWS = 0  # canvas rows [0, _HIDDEN_ROWS) end up under the indicator panel


def fast_path_status(*, refresh: bool = False) -> tuple[bool, str]:
    """Whether the fast renderer is safe to use with the installed Gymnasium/pygame.

    Returns ``(ok, reason)``. The result is cached; pass ``refresh=True`` to recompute
    (e.g. after monkeypatching :data:`EXPECTED_STOCK_SOURCE_SHA256` in a test).
    """
    global _STATUS, _HIDDEN_ROWS
    if _STATUS is not None and not refresh:
        return _STATUS
    try:
        digest = stock_source_sha256()
    except (OSError, TypeError) as exc:  # source not available
        _STATUS = (False, f"cannot read the source of the stock CarRacing methods ({exc})")
        return _STATUS
    if digest != EXPECTED_STOCK_SOURCE_SHA256:
        _STATUS = (
            False,
            "the installed gymnasium "
            f"{gym.__version__} CarRacing differs from the one FastCarRacing was written "
            f"against (gymnasium {WRITTEN_AGAINST_GYMNASIUM}): source sha256 of "
            f"{', '.join(GUARDED_METHODS)} is {digest}, expected "
            f"{EXPECTED_STOCK_SOURCE_SHA256}",
        )
        return _STATUS
    if not _rotation_matches_pygame():
        _STATUS = (False, "numpy rotation does not match pygame.math.Vector2.rotate_rad bitwise")
        return _STATUS
    _HIDDEN_ROWS = _panel_hidden_rows()
    _STATUS = (True, "ok")
    return _STATUS


_SKIP_MARGIN = 4.0
_SKIP_X_LO = -_SKIP_MARGIN
_SKIP_X_HI = _WINDOW_W + _SKIP_MARGIN
_SKIP_Y_HI = _WINDOW_H + _SKIP_MARGIN

_COVER_MARGIN = 8.0  # pixels; integer truncation in gfxdraw moves vertices by < 1 px
_COVER_CORNERS = (
    (-_COVER_MARGIN, -_COVER_MARGIN),
    (_WINDOW_W + _COVER_MARGIN, -_COVER_MARGIN),
    (_WINDOW_W + _COVER_MARGIN, _WINDOW_H + _COVER_MARGIN),
    (-_COVER_MARGIN, _WINDOW_H + _COVER_MARGIN),
)


def _covers_window(quad: list) -> bool:
    """True if the convex quad contains the window grown by ``_COVER_MARGIN`` pixels.

    >>> _covers_window([[-50.0, -50.0], [1050.0, -50.0], [1050.0, 850.0], [-50.0, 850.0]])
    True
    >>> _covers_window([[0.0, 0.0], [1050.0, -50.0], [1050.0, 850.0], [-50.0, 850.0]])
    False
    """
    if any(abs(v) > 30000.0 for p in quad for v in p):  # stay far from Sint16 wrap-around
        return False
    sign = 0
    for i in range(4):
        x1, y1 = quad[i]
        x2, y2 = quad[(i + 1) % 4]
        ex, ey = x2 - x1, y2 - y1
        for qx, qy in _COVER_CORNERS:
            cross = ex * (qy - y1) - ey * (qx - x1)
            if cross == 0:
                return False
            side = 1 if cross > 0 else -1
            if sign == 0:
                sign = side
            elif side != sign:
                return False
    return True


#: sha256 of the stock ``CarRacing.step`` source that :class:`DeferredRender` was checked
#: against: ``step`` renders ``state_pixels`` after the physics and before it subtracts the
#: 0.1 frame cost from ``reward``; nothing else it does afterwards is drawn.
EXPECTED_STEP_SOURCE_SHA256 = "de283b9e2051b893b12077bb8150c0957bc8727b0cb517db17e003aa40f75613"


def deferred_render_status() -> tuple[bool, str]:
    """Whether deferring the observation render is exact for the installed ``CarRacing.step``."""
    try:
        src = inspect.getsource(CarRacing.step)
    except (OSError, TypeError) as exc:
        return False, f"cannot read the source of CarRacing.step ({exc})"
    digest = hashlib.sha256(src.encode()).hexdigest()
    if digest != EXPECTED_STEP_SOURCE_SHA256:
        return False, (
            f"the installed CarRacing.step (sha256 {digest}) is not the one deferred rendering "
            f"was checked against (gymnasium {WRITTEN_AGAINST_GYMNASIUM})"
        )
    return True, "ok"


class DeferredRender:
    """Render the ``state_pixels`` observation only when somebody will look at it.

    CarRacing's ``step`` renders the observation on every physics frame, but with action repeat
    K the agent sees only the last frame of the K. Rendering has no effect on the physics,
    rewards or termination, so the K-1 hidden renders can be skipped. While ``defer_render``
    is True, ``step`` leaves ``state`` as ``None`` and notes the one input of the frame that
    ``step`` changes after rendering (``reward``, printed in the score box: ``step`` subtracts
    the 0.1 frame cost after it renders). :meth:`render_deferred` then draws that frame exactly
    as ``step`` would have (same car pose, tiles, particles, time and score).

    Only the env's observation is deferred: ``render_mode="human"`` and ``"rgb_array"`` go
    through ``render()`` as before (and :class:`dqnlib.wrappers.ActionRepeat` does not defer
    when a render mode is set, so videos keep every frame).
    """

    defer_render = False
    _deferred_reward: float | None = None

    @property
    def supports_deferred_render(self) -> bool:
        """True when deferral is exact here (stock ``step`` unchanged) and no render mode is set."""
        return self.render_mode is None and _DEFERRED_OK[0]

    def _defer(self, mode: str) -> bool:
        if self.defer_render and mode == "state_pixels":
            self._deferred_reward = self.reward
            return True
        self._deferred_reward = None
        return False

    def _render(self, mode: str):
        if self._defer(mode):
            return None
        return super()._render(mode)

    def render_deferred(self) -> np.ndarray:
        """The observation of the last ``step`` (rendered now if it was deferred)."""
        if self._deferred_reward is None:
            return self.state
        reward, self.reward = self.reward, self._deferred_reward
        defer, self.defer_render = self.defer_render, False
        try:
            self.state = self._render("state_pixels")
        finally:
            self.reward, self.defer_render = reward, defer
        return self.state


_DEFERRED_OK = deferred_render_status()


class DeferredCarRacing(DeferredRender, CarRacing):
    """Stock ``CarRacing`` (stock renderer) with :class:`DeferredRender`."""


class FastCarRacing(DeferredRender, CarRacing):
    """``CarRacing`` with a vectorised, cached renderer; observations are byte-identical.

    Same constructor arguments as :class:`gymnasium.envs.box2d.car_racing.CarRacing`
    (``render_mode``, ``verbose``, ``lap_complete_percent``, ``domain_randomize``,
    ``continuous``). The ``"state_pixels"`` observation path (used by ``step``) and
    ``render_mode="rgb_array"`` use the fast renderer; ``"human"`` uses the stock
    ``_render`` (with the vectorised road drawing). The class is not registered and
    not wrapped; see :func:`make_car_racing_env`.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        ok, reason = fast_path_status()
        self._fast_enabled = ok
        if not ok:
            warnings.warn(
                f"FastCarRacing uses the stock CarRacing rendering: {reason}", stacklevel=2
            )
        self._fast_road_src: list | None = None
        self._fast_road_len = -1
        self._fast_x: np.ndarray | None = None
        self._fast_y: np.ndarray | None = None
        self._fast_road_colors: list = []
        self._fast_font = None
        self._fast_text_cache: dict[str, object] = {}
        self._fast_fill_cache: dict[tuple, int] = {}
        self._fast_canvas = None
        self._fast_flipped = None

    # ------------------------------------------------------------------ caches
    def _fast_prepare_episode(self) -> None:
        """(Re)build the static vertex arrays when ``road_poly`` is a new list."""
        road_poly = self.road_poly
        if road_poly is self._fast_road_src and len(road_poly) == self._fast_road_len:
            return
        if road_poly:
            road = np.array(
                [[(p[0], p[1]) for p in poly] for poly, _ in road_poly], dtype=np.float64
            )
            allv = np.concatenate([_BACKGROUND, road], axis=0)
        else:
            allv = _BACKGROUND
        self._fast_x = np.ascontiguousarray(allv[:, :, 0])
        self._fast_y = np.ascontiguousarray(allv[:, :, 1])
        # The colour objects are shared with the Box2D tiles (FrictionDetector mutates
        # them in place when a tile is touched), so keep references and convert per frame.
        self._fast_road_colors = [color for _, color in road_poly]
        self._fast_road_src = road_poly
        self._fast_road_len = len(road_poly)

    def _fast_score_text(self, string: str):
        text = self._fast_text_cache.get(string)
        if text is None:
            if self._fast_font is None:
                self._fast_font = pygame.font.Font(pygame.font.get_default_font(), 42)
            text = self._fast_font.render(string, True, (255, 255, 255), (0, 0, 0))
            if len(self._fast_text_cache) > 512:
                self._fast_text_cache.clear()
            self._fast_text_cache[string] = text
        return text

    # --------------------------------------------------------------- rendering
    def _fast_fill_value(self, color) -> int | None:
        """Raw pixel value that ``gfxdraw.filled_polygon(self.surf, ..., color)`` writes.

        Found by drawing the same call on a tiny scratch surface of the same pixel format,
        so the colour conversion is pygame's own. ``None`` if the colour is not opaque.
        """
        key = (type(color), str(getattr(color, "dtype", "")), tuple(np.asarray(color).tolist()))
        value = self._fast_fill_cache.get(key)
        if value is None:
            scratch = pygame.Surface((4, 4), 0, self.surf)
            cover = [(-8.0, -8.0), (12.0, -8.0), (12.0, 12.0), (-8.0, 12.0)]
            gfxdraw.filled_polygon(scratch, cover, color)
            opaque = len(key[2]) == 3 or (len(key[2]) == 4 and int(key[2][3]) == 255)
            value = scratch.get_at_mapped((1, 1)) if opaque else -1
            if len(self._fast_fill_cache) > 64:
                self._fast_fill_cache.clear()
            self._fast_fill_cache[key] = value
        return None if value < 0 else value

    def _render_road(self, zoom, translation, angle):
        if not self._fast_enabled:
            return super()._render_road(zoom, translation, angle)
        self._fast_prepare_episode()
        X, Y = self._fast_x, self._fast_y
        # Same operations/order as Vector2(p).rotate_rad(angle) then p * zoom + translation.
        c, s = pygame.math.Vector2(1.0, 0.0).rotate_rad(angle)
        tx, ty = translation[0], translation[1]
        px = (c * X - s * Y) * zoom + tx
        py = (s * X + c * Y) * zoom + ty
        # Stock culling rule: drawn iff any vertex lies in the window grown by MAX_SHAPE_DIM.
        inside = (_X_LO <= px) & (px <= _X_HI) & (_Y_LO <= py) & (py <= _Y_HI)
        visible = inside.any(axis=1)
        visible[0] = False  # the playfield background (clip=False) is handled below
        idx = np.flatnonzero(visible)
        # Of those, leave out draw calls that provably change no visible pixel: polygons
        # entirely outside the window, or entirely in the canvas rows that end up under
        # the opaque indicator panel after the flip (each gfxdraw call only writes pixels
        # within ~1 px of its integer-truncated vertices; the margin is 4 px).
        pxv = px[idx]
        pyv = py[idx]
        shown = ~(
            (pxv.max(axis=1) < _SKIP_X_LO)
            | (pxv.min(axis=1) > _SKIP_X_HI)
            | (pyv.min(axis=1) > _SKIP_Y_HI)
            | (pyv.max(axis=1) < _HIDDEN_ROWS - _SKIP_MARGIN)
        )
        idx = idx[shown]
        polys = np.stack((pxv[shown], pyv[shown]), axis=-1).tolist()

        surf = self.surf
        aapolygon = gfxdraw.aapolygon
        filled_polygon = gfxdraw.filled_polygon

        # Background. When the playfield square contains the whole window with a margin,
        # its aapolygon touches no pixel and its filled_polygon sets every pixel to the
        # same value, so a plain fill with that exact value is equivalent (and also
        # replaces clearing the reused canvas).
        bg_color = self.bg_color
        field = np.stack((px[0], py[0]), axis=-1).tolist()
        fill_value = self._fast_fill_value(bg_color) if _covers_window(field) else None
        shown_rows = pygame.Rect(0, _HIDDEN_ROWS, _WINDOW_W, _WINDOW_H - _HIDDEN_ROWS)
        if fill_value is not None:
            surf.fill(fill_value, shown_rows)
        else:
            if surf is self._fast_canvas:
                surf.fill(0, shown_rows)  # the stock code draws onto a fresh (zeroed) Surface
            aapolygon(surf, field, bg_color)
            filled_polygon(surf, field, bg_color)

        grass_color = self.grass_color
        road_colors = self._fast_road_colors
        first_road = _N_GRASS + 1
        for i, poly in zip(idx.tolist(), polys, strict=True):
            if i >= first_road:
                color = [int(c) for c in road_colors[i - first_road]]
            else:
                color = grass_color
            aapolygon(surf, poly, color)
            filled_polygon(surf, poly, color)

    def _render(self, mode: str):
        if self._defer(mode):
            return None
        if not self._fast_enabled or mode not in ("state_pixels", "rgb_array"):
            return CarRacing._render(self, mode)
        # --- below mirrors stock CarRacing._render for the non-"human" modes ---
        pygame.font.init()
        if self.clock is None:
            self.clock = pygame.time.Clock()

        if "t" not in self.__dict__:
            return  # reset() not called yet

        # Reused canvas instead of a fresh Surface each frame; _render_road clears/fills it.
        canvas = self._fast_canvas
        if canvas is None:
            canvas = self._fast_canvas = pygame.Surface((_WINDOW_W, _WINDOW_H))
            self._fast_flipped = pygame.Surface((_WINDOW_W, _WINDOW_H), 0, canvas)
        self.surf = canvas

        assert self.car is not None
        angle = -self.car.hull.angle
        zoom = 0.1 * _SCALE * max(1 - self.t, 0) + _ZOOM * _SCALE * min(self.t, 1)
        scroll_x = -(self.car.hull.position[0]) * zoom
        scroll_y = -(self.car.hull.position[1]) * zoom
        trans = pygame.math.Vector2((scroll_x, scroll_y)).rotate_rad(angle)
        trans = (_WINDOW_W / 2 + trans[0], _WINDOW_H / 4 + trans[1])

        self._render_road(zoom, trans, angle)
        self.car.draw(
            self.surf, zoom, trans, angle, mode not in ["state_pixels_list", "state_pixels"]
        )

        # pygame.transform.flip(canvas, False, True) into a reused surface; the rows that
        # the indicator panel overwrites next are not copied.
        flipped = self._fast_flipped
        src = pygame.surfarray.pixels2d(canvas)
        dst = pygame.surfarray.pixels2d(flipped)
        n_shown = _WINDOW_H - _HIDDEN_ROWS
        np.copyto(dst[:, :n_shown], src[:, ::-1][:, :n_shown])
        del src, dst  # unlock the surfaces
        self.surf = flipped

        self._render_indicators(_WINDOW_W, _WINDOW_H)

        try:
            text = self._fast_score_text(f"{self.reward:04.0f}")
        except pygame.error:  # font module was re-initialised (e.g. pygame.quit())
            self._fast_font = None
            self._fast_text_cache.clear()
            pygame.font.init()
            text = self._fast_score_text(f"{self.reward:04.0f}")
        text_rect = text.get_rect()
        text_rect.center = (60, _WINDOW_H - _WINDOW_H * 2.5 / 40.0)
        self.surf.blit(text, text_rect)

        if mode == "rgb_array":
            return self._create_image_array(self.surf, (_VIDEO_W, _VIDEO_H))
        return self._create_image_array(self.surf, (_STATE_W, _STATE_H))

    def close(self):
        self._fast_font = None
        self._fast_text_cache.clear()
        self._fast_canvas = self._fast_flipped = None
        super().close()


def make_car_racing_env(
    fast: bool = True,
    *,
    render_mode: str | None = None,
    lap_complete_percent: float = 0.95,
    domain_randomize: bool = False,
    continuous: bool = True,
    verbose: bool = False,
    max_episode_steps: int | None = 1000,
) -> gym.Env:
    """Build a CarRacing-v3 env without going through the Gymnasium registry.

    Args:
        fast: use :class:`FastCarRacing` (byte-identical observations, ~2.5x faster).
            If the installed Gymnasium's CarRacing differs from the one this module
            was written against, a ``UserWarning`` is issued and the stock
            ``CarRacing`` is returned instead.
        render_mode, lap_complete_percent, domain_randomize, continuous, verbose:
            passed to ``CarRacing``; the defaults are those of ``gymnasium.make``
            ("CarRacing-v3" is continuous by default).
        max_episode_steps: wrap in ``TimeLimit(env, max_episode_steps)`` like
            ``gymnasium.make("CarRacing-v3")`` does (1000). ``None`` returns the
            unwrapped env. (``gymnasium.make`` also adds ``OrderEnforcing`` and
            ``PassiveEnvChecker``, which do not change observations; they are not
            added here.)
    """
    cls: type[CarRacing] = DeferredCarRacing
    if fast:
        ok, reason = fast_path_status()
        if ok:
            cls = FastCarRacing
        else:
            warnings.warn(
                f"make_car_racing_env(fast=True) falls back to the stock CarRacing: {reason}",
                stacklevel=2,
            )
    env: gym.Env = cls(
        render_mode=render_mode,
        verbose=verbose,
        lap_complete_percent=lap_complete_percent,
        domain_randomize=domain_randomize,
        continuous=continuous,
    )
    if max_episode_steps is not None:
        env = TimeLimit(env, max_episode_steps=max_episode_steps)
    return env
