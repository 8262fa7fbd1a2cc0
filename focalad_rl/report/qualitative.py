"""Qualitative evidence: the closed-loop episodes where "before" and "after" part ways, replayed and drawn.

Both policies played the same (scenario, seed) episodes, so their records pair up. An episode is "fixed" when
"before" failed (any ending but the time limit) and "after" did not, "regressed" for the reverse. Each chosen
episode is replayed once per policy (same env config and seed as the evaluation, the same deterministic
:class:`~focalad_rl.evaluation.policies.FocalADPolicy` actions; an episode of a mined scenario file with its mined
adversary draw, as :func:`~focalad_rl.evaluation.scenario_file.replay` plays it) and every decision is drawn as an ego-centred
bird's-eye view (:func:`focalad_rl.envs.render.ego_view`: road up, 7 px/m by default, so a car is 35 x 14 px)
with the model's plan, predicted motions and ELAI's numbered top-k links (:mod:`focalad_rl.report.overlay`).

Outputs per episode: one animated GIF with before and after side by side on the same clock (a policy whose
episode ended holds its last frame, stamped with how it ended), and a PNG strip of a few of those moments. The
replay's own outcome is stored next to the evaluation's so a mismatch is visible, not hidden.

When no episode differs, the first adversarial episode is shown as an "example" (labelled so) when
``fallback_example`` is set: the report still shows what the model attends to.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from PIL import Image, ImageDraw

import focalad_rl.envs  # noqa: F401  (registers the focalad/* ids)
from focalad_rl.config import param
from focalad_rl.envs.render import EgoView, ego_view, font, role_color
from focalad_rl.episode_log import HEADING, X, Y
from focalad_rl.evaluation.policies import FocalADPolicy
from focalad_rl.metrics.episode_metrics import EpisodeRecord
from focalad_rl.report.overlay import draw_evidence, step_evidence
from focalad_rl.scene import POLICY_DT, env_id, scene_from_observation

KINDS = {"fixed": "before failed, after did not", "regressed": "after failed, before did not",
         "example": "no episode differs between before and after; an example episode"}
HEADER_PX, FOOTER_PX, GAP_PX, MARGIN_PX = 48, 92, 10, 6  # layout of one animation frame around the two views
PAPER = (255, 255, 255)
INK = (25, 25, 25)
MUTED = (110, 110, 110)
ENDED = (190, 0, 0)
ROLE_NAMES = {"adversary": "adversary", "ego": "ego", "?": "unmatched"}  # others: "trap car" or "traffic"
END_HOLD_MS = 2500  # the last frame stays up long enough to read how the episodes ended


@dataclass
class QualitativeConfig:
    """``focalad-rl report`` section ``qualitative``."""

    max_per_kind: int = param(2, low=0, high=50, doc="episodes shown per kind (fixed / regressed); 0 = none")
    strip_frames: int = param(4, low=1, high=16, doc="moments (before | after pairs) in the PNG strip")
    gif: bool = param(True, doc="also write the animated GIF (before | after side by side) per episode")
    pixels_per_m: float = param(7.0, low=2.0, high=20.0, doc="ego-view resolution, px per metre")
    frame_ms: int = param(700, low=100, high=5000, doc="animation time per decision (0.5 s of driving), ms")
    fallback_example: bool = param(True, doc="show one example episode when no episode differs")


def failed(record: dict[str, Any]) -> bool:
    """The record's failure flag (any ending but the time limit); derived for records that predate the key."""
    if "failure" in record:
        return bool(record["failure"])
    return EpisodeRecord.from_dict(record).failure


def contrasting_episodes(before: list[dict[str, Any]], after: list[dict[str, Any]], max_per_kind: int,
                         fallback_example: bool = True) -> list[dict[str, Any]]:
    """Pair closed-loop records by (scenario, seed) and pick the episodes whose failure outcomes differ.

    Returns:
        ``[{"kind", "scenario", "seed", "episode", "before_failed", "after_failed"}, ...]``: up to
        ``max_per_kind`` "fixed" then "regressed" episodes in record order, or one "example" when none differ.
    """
    after_by_key = {(r["scenario"], r["seed"]): r for r in after}
    pairs = [(b, after_by_key[(b["scenario"], b["seed"])]) for b in before if (b["scenario"], b["seed"]) in
             after_by_key]
    chosen: list[dict[str, Any]] = []
    for kind, wanted in (("fixed", (True, False)), ("regressed", (False, True))):
        matches = [(b, a) for b, a in pairs if (failed(b), failed(a)) == wanted]
        chosen += [_case(kind, b, a) for b, a in matches[:max_per_kind]]
    if not chosen and fallback_example and pairs and max_per_kind > 0:
        adversarial = [(b, a) for b, a in pairs if b["scenario"] != "nominal"] or pairs
        chosen.append(_case("example", *adversarial[0]))
    return chosen


def _case(kind: str, before: dict[str, Any], after: dict[str, Any]) -> dict[str, Any]:
    return {"kind": kind, "scenario": before["scenario"], "seed": int(before["seed"]),
            "episode": int(before.get("episode", -1)), "before_failed": failed(before),
            "after_failed": failed(after)}


def ego_view_config(config: QualitativeConfig):
    """The :class:`focalad_rl.envs.render.EgoView` of the report's animations."""
    return EgoView(pixels_per_m=config.pixels_per_m, ahead_m=65.0, behind_m=20.0, side_m=15.0)


def replay_with_evidence(checkpoint: str | Path, scenario: str, seed: int, difficulty: float, duration: float,
                         label: str, view, env_section: dict[str, Any] | None = None,
                         adversary: dict[str, float] | None = None) -> dict[str, Any]:
    """Play one episode with ``checkpoint`` and draw each decision's evidence on an ego view ``view``;
    ``env_section``: further env config, merged after the protocol's and the policy's keys as the closed loop
    does; ``adversary``: the adversary's parameters fixed by name (a mined draw, set at reset as
    :func:`~focalad_rl.evaluation.closed_loop.run_episode` does), else drawn at ``difficulty``.

    Returns:
        ``{"frames": [[H, W, 3] uint8, ...] (one per decision, plus the final state), "times": [s, ...],
        "speeds": [m/s, ...], "links": [[DrawnLink, ...] per frame], "failed": bool, "ending": "collision" |
        "off road" | "time limit" | "terminated", "end_time": s}``.
    """
    policy = FocalADPolicy(checkpoint, name=label)  # the evaluation's exact action rule
    env = gym.make(env_id(scenario),
                   config={**policy.env_config, "difficulty": difficulty, "duration": duration,
                                               **(env_section or {})})
    obs, info = env.reset(seed=seed, options={"config": {"adversary": dict(adversary)}} if adversary else None)
    base = env.unwrapped
    out: dict[str, Any] = {"frames": [], "times": [], "speeds": [], "links": []}
    terminated = truncated = False
    step = 0
    while True:
        canvas = ego_view(env, view)
        ego = base.ground_truth.snapshots[-1].states[0]  # the pose the observation's ego frame is built on
        links = []
        if not (terminated or truncated):
            with torch.no_grad():
                output = policy.model(scene_from_observation(obs).unsqueeze(0))
            links = draw_evidence(canvas, step_evidence(obs, output, ego[[X, Y]], float(ego[HEADING])))
        out["frames"].append(canvas.finish())
        out["times"].append(step * POLICY_DT)
        out["speeds"].append(float(base.vehicle.speed))
        out["links"].append(links)
        if terminated or truncated:
            break
        obs, _, terminated, truncated, info = env.step(policy.act(obs))
        step += 1
    env.close()
    if info["crashed"]:
        ending = "collision"
    elif not info["on_road"]:
        ending = "off road"
    else:
        ending = "time limit" if truncated and not terminated else "terminated"
    return {**out, "failed": ending != "time limit", "ending": ending, "end_time": out["times"][-1]}


def compose_frame(case: dict[str, Any], replays: dict[str, dict[str, Any]], index: int) -> np.ndarray:
    """Moment ``index`` (decisions since the start) of every replay side by side, [H, W, 3] uint8.

    Above each view: the policy, its speed, and once its episode is over how it ended (red); below: ELAI's
    top-k picks as "rank α" with a swatch in the colour of the car each one points at.
    """
    panels = list(replays.values())
    width, height = panels[0]["frames"][0].shape[1], panels[0]["frames"][0].shape[0]
    image = Image.new("RGB", (2 * MARGIN_PX + len(panels) * width + (len(panels) - 1) * GAP_PX,
                              HEADER_PX + height + FOOTER_PX), PAPER)
    draw = ImageDraw.Draw(image)
    title = f"{case['scenario']} · seed {case['seed']} · t = {index * POLICY_DT:.1f} s"
    draw.text((image.width / 2, 4), title, fill=INK, font=font(14), anchor="mt")
    for p, (label, replay) in enumerate(replays.items()):
        x0 = MARGIN_PX + p * (width + GAP_PX)
        i = min(index, len(replay["frames"]) - 1)
        over = index >= len(replay["frames"]) - 1
        image.paste(Image.fromarray(replay["frames"][i]), (x0, HEADER_PX))
        draw.text((x0, 24), label, fill=INK, font=font(14))
        status = (f"{replay['ending']} at {replay['end_time']:.1f} s" if over
                  else f"{replay['speeds'][i]:.1f} m/s")
        draw.text((x0 + width, 26), status, fill=ENDED if over and replay["failed"] else MUTED, font=font(12),
                  anchor="ra")
        links = replay["links"][i]
        y = HEADER_PX + height + 4
        draw.text((x0, y), "ELAI top-k (rank α):" if links else ("episode over" if over else "no ELAI links"),
                  fill=MUTED, font=font(11))
        for j, link in enumerate(links[:5]):  # k is 5 for the shipped model
            lx, ly = x0, y + 16 + j * 14
            draw.rectangle([lx, ly + 2, lx + 9, ly + 11], fill=role_color(link.role), outline=INK)
            name = ROLE_NAMES.get(link.role, "trap car" if link.role.startswith("adversary-") else "traffic")
            where = f"{abs(link.ahead_m):.0f} m {'ahead' if link.ahead_m >= 0 else 'behind'}"
            draw.text((lx + 13, ly), f"{link.rank}  α {link.alpha:.2f}  {name}, {where}", fill=INK, font=font(11))
    return np.asarray(image)


def write_evidence(case: dict[str, Any], checkpoints: dict[str, str], difficulty: float, duration: float,
                   out_dir: str | Path, config: QualitativeConfig, relative_to: str | Path,
                   env: dict[str, Any] | None = None) -> dict[str, Any]:
    """Replay ``case`` with each of ``checkpoints`` ({"before": dir, "after": dir}) under the evaluation's env
    section ``env`` (and, for an episode of a mined file, with its draw ``case["adversary"]``) and write its files.

    Returns:
        ``case`` plus ``{"replay_failed": {label: bool}, "replay_endings": {label: str}, "replay_matches": bool,
        "steps": {label: decisions}, "frame_size": [W, H] of the animation, "files": {"strip": path,
        "animation": path}}`` with paths relative to ``relative_to`` (the report directory).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = f"{case['kind']}-{case['scenario']}-seed{case['seed']}"
    view = ego_view_config(config)
    replays = {label: replay_with_evidence(path, case["scenario"], case["seed"], difficulty, duration, label, view,
                                           env, case.get("adversary"))
               for label, path in checkpoints.items()}
    length = max(len(r["frames"]) for r in replays.values())
    moments = [compose_frame(case, replays, i) for i in range(length)]
    files: dict[str, str] = {}
    if config.gif:
        path = out_dir / f"{stem}.gif"
        frames = [Image.fromarray(m) for m in moments]
        durations = [config.frame_ms] * (len(frames) - 1) + [END_HOLD_MS]
        frames[0].save(path, save_all=True, append_images=frames[1:], duration=durations, loop=0, optimize=True)
        files["animation"] = str(path.relative_to(relative_to))
    picks = np.unique(np.linspace(0, length - 1, config.strip_frames).round().astype(int))
    gap = np.full((moments[0].shape[0], 12, 3), 235, dtype=np.uint8)  # a grey rule between moments
    strip_parts = []
    for i in picks:
        strip_parts += [moments[i], gap]
    strip = out_dir / f"{stem}-strip.png"
    Image.fromarray(np.concatenate(strip_parts[:-1], axis=1)).save(strip, optimize=True)
    files["strip"] = str(strip.relative_to(relative_to))
    outcome = {label: r["failed"] for label, r in replays.items()}
    expected = {"before": case["before_failed"], "after": case["after_failed"]}
    return {**case, "replay_failed": outcome, "replay_endings": {k: r["ending"] for k, r in replays.items()},
            "replay_matches": all(outcome[k] == expected[k] for k in outcome if k in expected),
            "steps": {label: len(r["frames"]) - 1 for label, r in replays.items()},
            "frame_size": [int(moments[0].shape[1]), int(moments[0].shape[0])], "files": files}
