"""Rendering: rgb_array frames with the ego's plan and the adversary highlighted, and GIF export.

    python -m focalad_rl.envs.render --all --driver expert --out runs/gifs        # one GIF per scenario
    python -m focalad_rl.envs.render --scenario cut-in --seed 3 --driver constant-velocity --out runs/gifs

Frames come from highway-env's pygame viewer in ``rgb_array`` mode. Do not set ``SDL_VIDEODRIVER=dummy``: with
it the frames come back black (leave it unset or use ``offscreen``).
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

ADVERSARY_COLOR = (230, 40, 40)
SUPPORT_COLOR = (240, 150, 40)  # the blocking / slowing cars that set the trap
PLAN_COLOR = (30, 90, 230)
EGO_COLOR = (50, 200, 0)


def highlight_adversaries(env) -> None:
    """Colour the ego green, the adversary red and its supporting cars orange (highway-env draws ``vehicle.color``)."""
    for v in env.unwrapped.road.vehicles:
        role = getattr(v, "role", "background")
        if role == "ego":
            v.color = EGO_COLOR
        elif role == "adversary":
            v.color = ADVERSARY_COLOR
        elif role.startswith("adversary-"):
            v.color = SUPPORT_COLOR


def frame_with_plan(env) -> np.ndarray:
    """The current rgb frame [H, W, 3] uint8 with the ego's plan drawn as a polyline of dots."""
    from PIL import Image, ImageDraw

    base = env.unwrapped
    frame = base.render()
    ego = base.vehicle
    reference = getattr(ego, "reference", None)
    if reference is None or base.viewer is None:
        return frame
    surface = base.viewer.sim_surface
    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image)
    pixels = [surface.pos2pix(float(x), float(y)) for x, y in reference.points]
    draw.line(pixels, fill=PLAN_COLOR, width=2)
    for px, py in pixels[1:]:
        draw.ellipse([px - 3, py - 3, px + 3, py + 3], fill=PLAN_COLOR)
    return np.asarray(image)


def record_episode(env_id: str, seed: int, policy: Callable | str = "expert", path: str | Path | None = None,
                   config: dict | None = None, fps: int = 2) -> list[np.ndarray]:
    """Run one episode and return its frames (one per decision); write a GIF when ``path`` is given.

    Args:
        policy: "expert", "constant-velocity", or a callable ``obs -> [12] action``.
    """
    import gymnasium as gym
    import imageio

    import focalad_rl.envs  # noqa: F401
    from focalad_rl.envs.policies import constant_velocity_plan, null_action

    driver = "expert" if policy == "expert" else "policy"
    act = {"expert": lambda obs: null_action(), "constant-velocity": constant_velocity_plan}.get(policy, policy)
    env = gym.make(env_id, render_mode="rgb_array", config={**(config or {}), "ego_driver": driver})
    obs, _ = env.reset(seed=seed)
    highlight_adversaries(env)
    frames = [frame_with_plan(env)]
    done = False
    while not done:
        obs, _, term, trunc, _ = env.step(act(obs))
        highlight_adversaries(env)  # vehicles entering the window later are coloured too
        frames.append(frame_with_plan(env))
        done = term or trunc
    env.close()
    if path is not None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        imageio.mimsave(path, frames, duration=1000 / fps, loop=0)
    return frames


def main(argv: list[str] | None = None) -> int:
    from focalad_rl.scene import SCENARIOS

    parser = argparse.ArgumentParser(description="Record GIFs of suite scenarios.")
    parser.add_argument("--scenario", choices=SCENARIOS, default="cut-in")
    parser.add_argument("--all", action="store_true", help="one GIF per scenario")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--driver", choices=("expert", "constant-velocity"), default="expert")
    parser.add_argument("--out", type=Path, default=Path("runs/gifs"))
    args = parser.parse_args(argv)
    if os.environ.get("SDL_VIDEODRIVER") == "dummy":
        raise SystemExit("SDL_VIDEODRIVER=dummy renders black frames: unset it or use 'offscreen'")
    for scenario in SCENARIOS if args.all else (args.scenario,):
        path = args.out / f"{scenario}-{args.driver}-seed{args.seed}.gif"
        frames = record_episode(f"focalad/{scenario}-v0", args.seed, args.driver, path)
        print(f"{path}  ({len(frames)} frames)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
