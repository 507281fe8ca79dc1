"""Why the 900 recipe's random-colour runs fail where they fail: the road's gray contrast.

The recipe sees gray frames (Gymnasium's GrayscaleObservation: one luminance channel). With the
env's colour randomization, road and field colours are drawn independently, and on some tracks
they differ in hue but hardly in luminance: in gray the road all but vanishes. This script
reads each random-colour test track's colours (stock CarRacing-v3, ``domain_randomize=True``,
reset with the test seed, as the evaluation does), computes the road's contrast against the
field in gray levels and in RGB, and sets it beside each part1_900 run's return on that track
(its eval_200.json). The RGB runs of part1_900_rgb (which see colour, not gray) are set beside
them on the same tracks.

    python experiments/colour_contrast.py        # -> results/carracing/colour_contrast_900.json
    python experiments/colour_contrast.py --campaign results/carracing/part1_900  # one campaign

With several campaign folders, a run is named ``<campaign folder>/<run>``; with one, by its run
name alone.

No training, no policy runs: about a minute on one core (100 env resets).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dqnlib.carracing import make_carracing  # noqa: E402

LOW = 12.0
"""Gray levels (of 255): a road whose luminance is closer than this to the field's (both of
its shades) counts as low-contrast."""


def gray_weights() -> np.ndarray:
    """The RGB -> gray weights GrayscaleObservation applies, checked on a real frame: the
    wrapped env's gray observation must equal these weights applied to the raw RGB frame."""
    w = np.array([0.2125, 0.7154, 0.0721])
    env = make_carracing(frame_stack=1, action_repeat=1, resize=None, fast=False)
    obs, _ = env.reset(seed=0)
    for _ in range(60):
        obs, *_ = env.step(3)  # gas: past the zoom-in, road and grass in view
    mine = np.sum(np.multiply(env.unwrapped.state, w), axis=-1).astype(np.uint8)  # as it does
    if not np.array_equal(mine, obs[0]):
        raise RuntimeError("GrayscaleObservation's weights are not (0.2125, 0.7154, 0.0721)")
    env.close()
    return w


def track_colours(seeds: list[int]) -> list[dict[str, list[float]]]:
    env = gym.make("CarRacing-v3", domain_randomize=True, continuous=True)
    out = []
    for s in seeds:
        env.reset(seed=int(s))
        u = env.unwrapped
        out.append({k: [float(x) for x in getattr(u, f"{k}_color")]
                    for k in ("road", "bg", "grass")})  # fmt: skip
    env.close()
    return out


def contrast(road, fields, w) -> tuple[float, float]:
    """The road's contrast against the nearest of the field's shades: (gray levels, RGB
    distance). Gray is the weighted sum ``w`` of the RGB colour, as GrayscaleObservation's."""
    road, w = np.asarray(road, float), np.asarray(w, float)
    fields = [np.asarray(f, float) for f in fields]
    if not fields:
        raise ValueError("contrast needs at least one field colour")
    gray = min(abs(float(road @ w - f @ w)) for f in fields)
    rgb = min(float(np.linalg.norm(road - f)) for f in fields)
    return gray, rgb


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--campaign", nargs="+", metavar="FOLDER",
                    default=["results/carracing/part1_900", "results/carracing/part1_900_rgb"],
                    help="campaign folders whose runs' eval_200.json are read")  # fmt: skip
    ap.add_argument("--out", default="results/carracing/colour_contrast_900.json")
    a = ap.parse_args(argv)
    roots = [ROOT / c for c in a.campaign]
    for root in roots:
        if not root.is_dir():
            raise FileNotFoundError(f"no campaign folder {root}")
    runs = {}
    for root in roots:
        for d in sorted(p for p in root.iterdir() if (p / "eval_200.json").is_file()):
            ev = json.loads((d / "eval_200.json").read_text())["randomized"]
            meta = json.loads((d / "config.json").read_text())
            name = d.name if len(roots) == 1 else f"{root.name}/{d.name}"
            runs[name] = {"seeds": ev["seeds"], "returns": ev["returns"],
                          "trained_with_random_colours": bool(meta["env"].get("randomize")),
                          "frames": "gray" if meta["env"].get("grayscale", True) else "RGB",
                          "completed": bool(meta.get("completed"))}  # fmt: skip
    if not runs:
        where = ", ".join(str(r) for r in roots)
        raise FileNotFoundError(f"no run under {where} has an eval_200.json")
    seeds = next(iter(runs.values()))["seeds"]
    if any(r["seeds"] != seeds for r in runs.values()):
        raise ValueError("the runs' random-colour test seeds differ: not one track set")
    if not seeds:
        raise ValueError(f"the runs under {root} have no random-colour test tracks")
    for name, r in runs.items():
        if len(r["returns"]) != len(seeds):
            raise ValueError(
                f"{name}: {len(r['returns'])} random-colour returns for {len(seeds)} test seeds"
            )
    w = gray_weights()
    colours = track_colours(seeds)
    pairs = [contrast(c["road"], [c["bg"], c["grass"]], w) for c in colours]
    gray, rgb = (np.array(x, float) for x in zip(*pairs, strict=True))
    low = gray < LOW
    summary = {}
    for name, r in runs.items():
        ret = np.array(r["returns"], float)
        summary[name] = {
            "trained_with_random_colours": r["trained_with_random_colours"],
            "frames": r["frames"],
            "completed": r["completed"],
            "mean": float(ret.mean()),
            "mean_low_contrast": float(ret[low].mean()) if low.any() else None,
            "mean_rest": float(ret[~low].mean()) if (~low).any() else None,
            "below_300": int((ret < 300).sum()),
            "below_300_low_contrast": int((ret[low] < 300).sum()),
            "corr_gray_contrast_return": float(np.corrcoef(gray, ret)[0, 1]),
        }
    out = {
        "what": "random-colour test tracks of part1_900 (and part1_900_rgb): the road's "
        "contrast against the field (the nearer of its two shades, bg and grass), in gray "
        "levels (Gymnasium's GrayscaleObservation weights) and as an RGB distance, beside "
        "each run's return",
        "command": "python experiments/colour_contrast.py --campaign " + " ".join(a.campaign),
        "gray_weights": w.tolist(),
        "low_contrast_below": LOW,
        "tracks": len(seeds),
        "low_contrast_tracks": int(low.sum()),
        "rgb_distance_of_low_contrast_tracks": {
            "min": float(rgb[low].min()) if low.any() else None,
            "median": float(np.median(rgb[low])) if low.any() else None,
        },
        "per_track": [
            {
                "seed": int(s),
                "gray_contrast": round(float(g), 3),
                "rgb_distance": round(float(d), 3),
                **c,
            }
            for s, g, d, c in zip(seeds, gray, rgb, colours, strict=True)
        ],  # fmt: skip
        "runs": summary,
    }
    path = ROOT / a.out
    path.write_text(json.dumps(out, indent=1) + "\n")

    def f(x):
        return "-" if x is None else f"{round(x)}"  # round: no "-0" for a mean of -0.4

    for name, s in summary.items():
        print(f"{name}: mean {f(s['mean'])}; {low.sum()} low-contrast tracks "
              f"{f(s['mean_low_contrast'])}, the other {(~low).sum()} {f(s['mean_rest'])}; "
              f"{s['below_300_low_contrast']} of its {s['below_300']} returns below 300 on "
              "low-contrast tracks")  # fmt: skip
    print(f"wrote {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}")
    return out


if __name__ == "__main__":
    main()
