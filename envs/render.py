"""Rendering: rgb_array frames with the ego's plan and the adversary highlighted, and GIF export.

    python -m focalad_rl.envs.render --all --driver expert --out runs/gifs        # one GIF per scenario
    python -m focalad_rl.envs.render --scenario cut-in --seed 3 --driver constant-velocity --out runs/gifs

Two renderers:

* highway-env's pygame viewer in ``rgb_array`` mode (:func:`frame_with_plan`, :func:`record_episode`): the
  stock 800 x 240 strip. Do not set ``SDL_VIDEODRIVER=dummy``: with it the frames come back black (leave it
  unset or use ``offscreen``).
* :func:`ego_view`: an ego-centred bird's-eye view drawn with PIL from the road network and the vehicles
  (no pygame): the road's direction (world +x) points up, the ego sits at a fixed spot, world-fixed lane dashes
  show its motion, and everything is drawn ``supersample`` times larger and downsampled once at the end
  (smooth edges). Callers draw their own overlays on the returned :class:`EgoCanvas` in world coordinates.
"""

from __future__ import annotations

import argparse
import functools
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import imageio
import numpy as np
from highway_env.road.lane import LineType
from matplotlib import font_manager
from PIL import Image, ImageDraw, ImageFont

import focalad_rl.envs  # noqa: F401  (registers the focalad/* ids)
from focalad_rl.envs.registry import SCENARIOS
from focalad_rl.envs.simple_plans import constant_velocity_plan, null_action
from focalad_rl.scene import env_id

ADVERSARY_COLOR = (230, 40, 40)
SUPPORT_COLOR = (240, 150, 40)  # the blocking / slowing cars that set the trap
PLAN_COLOR = (30, 90, 230)
EGO_COLOR = (50, 200, 0)
TRAFFIC_COLOR = (120, 138, 165)  # background traffic: muted, so the ego and the adversaries stand out
VERGE_COLOR = (236, 241, 232)
ROAD_COLOR = (212, 212, 212)
MARKING_COLOR = (120, 120, 120)
EDGE_COLOR = (70, 70, 70)
CRASH_COLOR = (200, 0, 0)
DASH_M, GAP_M = 3.0, 6.0  # lane-line dashes, world-fixed so that the ego's speed is visible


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


def role_color(role: str) -> tuple[int, int, int]:
    """The fill colour of a vehicle with ``role`` ("ego", "adversary", "adversary-*", anything else)."""
    if role == "ego":
        return EGO_COLOR
    if role == "adversary":
        return ADVERSARY_COLOR
    return SUPPORT_COLOR if role.startswith("adversary-") else TRAFFIC_COLOR


@functools.lru_cache(maxsize=16)
def font(size: int):
    """A TrueType font of ``size`` px with Greek glyphs (matplotlib's bundled DejaVu Sans), else PIL's default."""
    try:
        return ImageFont.truetype(font_manager.findfont("DejaVu Sans"), size)
    except OSError:  # no font file: PIL's own scalable font
        return ImageFont.load_default(size=size)


@dataclass(frozen=True)
class EgoView:
    """Extent and resolution of :func:`ego_view`.

    Attributes:
        pixels_per_m: output resolution, px per metre (a 5 m car is 5 x this long).
        ahead_m, behind_m: visible road ahead of / behind the ego's centre, m.
        side_m: visible width on each side of the view's centre line, m. Laterally the view is centred on the
            road (so a lane change reads as the ego crossing the picture), shifted only to keep the ego inside.
        supersample: drawing scale before the final downsampling (1 = none).
    """

    pixels_per_m: float = 7.0
    ahead_m: float = 70.0
    behind_m: float = 25.0
    side_m: float = 14.0
    supersample: int = 2

    @property
    def size(self) -> tuple[int, int]:
        """Output (width, height), px."""
        return round(2 * self.side_m * self.pixels_per_m), round((self.ahead_m + self.behind_m) * self.pixels_per_m)


class EgoCanvas:
    """One ego-view frame being drawn: a PIL image at ``unit`` x the output size and the world → pixel map.

    Attributes:
        image, draw: the supersampled PIL image and its ImageDraw.
        unit: supersampled px per output px: multiply line widths, radii and font sizes by it.
        centre: [2] world position of the view's centre: the ego's x, the road's middle y, m.
        vehicles: ``[(world xy [2], role, crashed), ...]`` of the vehicles drawn, for labelling overlays.
    """

    def __init__(self, view: EgoView, centre: np.ndarray):
        self.view, self.unit = view, view.supersample
        self.centre = np.asarray(centre, dtype=np.float64)
        width, height = view.size
        self.image = Image.new("RGB", (width * self.unit, height * self.unit), VERGE_COLOR)
        self.draw = ImageDraw.Draw(self.image)
        self.scale = view.pixels_per_m * self.unit  # supersampled px per metre
        self.vehicles: list[tuple[np.ndarray, str, bool]] = []

    def to_pixel(self, x: float, y: float) -> tuple[float, float]:
        """World (x forward along the road, y towards the right-hand lanes), m → supersampled pixel; +x is up."""
        return (self.image.width / 2 + (y - self.centre[1]) * self.scale,
                self.view.ahead_m * self.scale - (x - self.centre[0]) * self.scale)

    def pixels(self, world: np.ndarray) -> list[tuple[float, float]]:
        """[P, 2] world points → P supersampled pixels."""
        return [self.to_pixel(float(x), float(y)) for x, y in np.asarray(world, dtype=np.float64)]

    def finish(self) -> np.ndarray:
        """The frame at output size, [H, W, 3] uint8."""
        image = self.image if self.unit == 1 else self.image.resize(self.view.size, Image.LANCZOS)
        return np.asarray(image)


def ego_view(env, view: EgoView = EgoView()) -> EgoCanvas:
    """Draw the road and every vehicle of ``env`` (a focalad env) around its ego; return the canvas."""
    base = env.unwrapped
    ego = np.asarray(base.vehicle.position, dtype=np.float64)
    lanes = [lane for ends in base.road.network.graph.values() for lane_list in ends.values() for lane in lane_list]
    edges = []  # lateral extent of the road at the ego, world y
    for lane in lanes:
        s = float(lane.local_coordinates(ego)[0])
        if 0.0 <= s <= lane.length:
            edges += [float(lane.position(s, side * lane.width_at(s) / 2)[1]) for side in (-1, 1)]
    middle = (min(edges) + max(edges)) / 2 if edges else ego[1]
    margin = max(view.side_m - 3.0, 0.0)  # keep the ego (and a car width) inside when it leaves the road
    canvas = EgoCanvas(view, np.array([ego[0], min(max(middle, ego[1] - margin), ego[1] + margin)]))
    for lane in lanes:
        _draw_lane(canvas, lane)
    for vehicle in sorted(base.road.vehicles, key=lambda v: getattr(v, "role", "") == "ego"):  # ego on top
        _draw_vehicle(canvas, vehicle)
    return canvas


def _draw_lane(canvas: EgoCanvas, lane) -> None:
    """Lane surface, then its two side lines (highway-env: side 0 at lateral −w/2, side 1 at +w/2)."""
    view = canvas.view
    here = float(lane.local_coordinates(canvas.centre)[0])
    start = max(0.0, here - view.behind_m - 10.0)
    end = min(float(lane.length), here + view.ahead_m + 10.0)
    if end <= start:
        return
    s = np.linspace(start, end, max(2, int((end - start) / 2.0) + 1))  # 2 m steps: curved lanes stay smooth
    width = np.array([lane.width_at(v) for v in s])
    left = [lane.position(v, -w / 2) for v, w in zip(s, width)]
    right = [lane.position(v, w / 2) for v, w in zip(s, width)]
    canvas.draw.polygon(canvas.pixels(np.array(left + right[::-1])), fill=ROAD_COLOR)
    line = max(1, round(0.15 * canvas.scale))  # 15 cm paint
    for side, points in ((0, left), (1, right)):
        kind = lane.line_types[side]
        if kind in (LineType.CONTINUOUS, LineType.CONTINUOUS_LINE):
            canvas.draw.line(canvas.pixels(np.array(points)), fill=EDGE_COLOR, width=line)
        elif kind == LineType.STRIPED:
            period = DASH_M + GAP_M
            for dash in np.arange(math.floor(start / period) * period, end, period):
                a, b = max(dash, start), min(dash + DASH_M, end)
                if b > a:
                    ends = [lane.position(v, (side - 0.5) * lane.width_at(v)) for v in (a, b)]
                    canvas.draw.line(canvas.pixels(np.array(ends)), fill=MARKING_COLOR, width=line)


def _draw_vehicle(canvas: EgoCanvas, vehicle) -> None:
    """A rotated box in the role's colour with a windscreen stripe at the front; crashed ones get a red cross."""
    role = getattr(vehicle, "role", "background")
    x, y = (float(c) for c in vehicle.position)
    heading = float(vehicle.heading)
    forward = np.array([math.cos(heading), math.sin(heading)])
    left = np.array([-forward[1], forward[0]])
    half_l, half_w = vehicle.LENGTH / 2, vehicle.WIDTH / 2
    centre = np.array([x, y])
    corners = [centre + forward * a * half_l + left * b * half_w for a, b in ((1, 1), (1, -1), (-1, -1), (-1, 1))]
    u = canvas.unit
    canvas.draw.polygon(canvas.pixels(np.array(corners)), fill=role_color(role), outline=(30, 30, 30), width=u)
    screen = [centre + forward * half_l * 0.45 + left * b * half_w * 0.75 for b in (1, -1)]
    canvas.draw.line(canvas.pixels(np.array(screen)), fill=(245, 245, 245), width=max(1, round(0.3 * canvas.scale)))
    crashed = bool(getattr(vehicle, "crashed", False))
    if crashed:
        a, b, c, d = canvas.pixels(np.array(corners))
        canvas.draw.line([a, c], fill=CRASH_COLOR, width=3 * u)
        canvas.draw.line([b, d], fill=CRASH_COLOR, width=3 * u)
    canvas.vehicles.append((centre, role, crashed))


def record_episode(env_id: str, seed: int, policy: Callable | str = "expert", path: str | Path | None = None,
                   config: dict | None = None, fps: int = 2) -> list[np.ndarray]:
    """Run one episode and return its frames (one per decision); write a GIF when ``path`` is given.

    Args:
        policy: "expert", "constant-velocity", or a callable ``obs -> [12] action``.
    """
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
        frames = record_episode(env_id(scenario), args.seed, args.driver, path)
        print(f"{path}  ({len(frames)} frames)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
