"""Qualitative evidence: the closed-loop episodes where "before" and "after" part ways, replayed and drawn.

Both policies played the same (scenario, seed) episodes, so their records pair up. An episode is "fixed" when
"before" collided and "after" did not, "regressed" for the reverse. Each chosen episode is replayed once per
policy with rendering on (same env config and seed as the evaluation, the same deterministic
:class:`~focalad_rl.evaluation.policies.FocalADPolicy` actions), and every decision's frame gets the model's
plan, predicted motions and ELAI links (:mod:`focalad_rl.report.overlay`). Outputs per episode: one GIF per
policy and a PNG strip (one column per policy, a few frames each, time running down). The replay's own
collision outcome is stored next to the evaluation's so a mismatch is visible, not hidden.

When no episode differs, the first adversarial episode is shown as an "example" (labelled so) when
``fallback_example`` is set: the report still shows what the model attends to.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from focalad_rl.config import param

KINDS = {"fixed": "before collided, after did not", "regressed": "after collided, before did not",
         "example": "no episode differs between before and after; an example episode"}


@dataclass
class QualitativeConfig:
    """``focalad-rl report`` section ``qualitative``."""

    max_per_kind: int = param(2, low=0, high=50, doc="episodes shown per kind (fixed / regressed); 0 = none")
    strip_frames: int = param(4, low=1, high=16, doc="frames per policy in the PNG strip")
    gif: bool = param(True, doc="also write one GIF per policy and episode")
    scale: float = param(0.6, low=0.1, high=1.0, doc="frame size factor (keeps index.html small)")
    fallback_example: bool = param(True, doc="show one example episode when no episode differs")


def contrasting_episodes(before: list[dict[str, Any]], after: list[dict[str, Any]], max_per_kind: int,
                         fallback_example: bool = True) -> list[dict[str, Any]]:
    """Pair closed-loop records by (scenario, seed) and pick the episodes whose collision outcomes differ.

    Returns:
        ``[{"kind", "scenario", "seed", "episode", "before_collided", "after_collided"}, ...]``: up to
        ``max_per_kind`` "fixed" then "regressed" episodes in record order, or one "example" when none differ.
    """
    after_by_key = {(r["scenario"], r["seed"]): r for r in after}
    pairs = [(b, after_by_key[(b["scenario"], b["seed"])]) for b in before if (b["scenario"], b["seed"]) in
             after_by_key]
    chosen: list[dict[str, Any]] = []
    for kind, wanted in (("fixed", (True, False)), ("regressed", (False, True))):
        matches = [(b, a) for b, a in pairs if (bool(b["collided"]), bool(a["collided"])) == wanted]
        chosen += [_case(kind, b, a) for b, a in matches[:max_per_kind]]
    if not chosen and fallback_example and pairs and max_per_kind > 0:
        adversarial = [(b, a) for b, a in pairs if b["scenario"] != "nominal"] or pairs
        chosen.append(_case("example", *adversarial[0]))
    return chosen


def _case(kind: str, before: dict[str, Any], after: dict[str, Any]) -> dict[str, Any]:
    return {"kind": kind, "scenario": before["scenario"], "seed": int(before["seed"]),
            "episode": int(before.get("episode", -1)), "before_collided": bool(before["collided"]),
            "after_collided": bool(after["collided"])}


def replay_with_evidence(checkpoint: str | Path, scenario: str, seed: int, difficulty: float, duration: float,
                         label: str, scale: float = 1.0) -> dict[str, Any]:
    """Play one episode with ``checkpoint`` and draw each decision's evidence.

    Returns:
        ``{"frames": [[H, W, 3] uint8, ...] (one per decision, plus the final state), "times": [s, ...],
        "collided": bool}``.
    """
    import gymnasium as gym
    import torch
    from PIL import Image

    import focalad_rl.envs  # noqa: F401  (registers the focalad/* ids)
    from focalad_rl.envs.ground_truth import HEADING, X, Y
    from focalad_rl.envs.render import highlight_adversaries
    from focalad_rl.evaluation.policies import FocalADPolicy
    from focalad_rl.report.overlay import draw_evidence, step_evidence
    from focalad_rl.scene import POLICY_DT, scene_from_observation

    if os.environ.get("SDL_VIDEODRIVER") == "dummy":
        raise RuntimeError("SDL_VIDEODRIVER=dummy renders black frames: unset it or use 'offscreen'")
    policy = FocalADPolicy(checkpoint, name=label)  # the evaluation's exact action rule
    env = gym.make(f"focalad/{scenario}-v0", render_mode="rgb_array",
                   config={**policy.env_config, "difficulty": difficulty, "duration": duration})
    obs, info = env.reset(seed=seed)
    base = env.unwrapped
    frames, times = [], []
    terminated = truncated = False
    step = 0
    while True:
        highlight_adversaries(env)  # vehicles entering the window later are coloured too
        frame = base.render()
        ego = base.ground_truth.snapshots[-1].states[0]  # the pose the observation's ego frame is built on
        t = step * POLICY_DT
        if terminated or truncated:
            end = "collided" if info["crashed"] else "end"
            frames.append(_draw_caption(frame, f"{label} | {scenario} seed {seed} | t={t:.1f}s | {end}"))
            times.append(t)
            break
        with torch.no_grad():
            output = policy.model(scene_from_observation(obs).unsqueeze(0))
        evidence = step_evidence(obs, output, ego[[X, Y]], float(ego[HEADING]))
        frames.append(draw_evidence(frame, base.viewer.sim_surface.pos2pix, evidence,
                                    caption=f"{label} | {scenario} seed {seed} | t={t:.1f}s"))
        times.append(t)
        obs, _, terminated, truncated, info = env.step(policy.act(obs))
        step += 1
    env.close()
    if scale != 1.0:
        size = (max(1, round(frames[0].shape[1] * scale)), max(1, round(frames[0].shape[0] * scale)))
        frames = [np.asarray(Image.fromarray(f).resize(size, Image.LANCZOS)) for f in frames]
    return {"frames": frames, "times": times, "collided": bool(info["crashed"])}


def _draw_caption(frame: np.ndarray, caption: str) -> np.ndarray:
    from PIL import Image, ImageDraw

    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image)
    box = draw.textbbox((4, 4), caption)
    draw.rectangle([box[0] - 1, box[1] - 1, box[2] + 1, box[3] + 1], fill=(255, 255, 255))
    draw.text((4, 4), caption, fill=(200, 0, 0))
    return np.asarray(image)


def write_evidence(case: dict[str, Any], checkpoints: dict[str, str], difficulty: float, duration: float,
                   out_dir: str | Path, config: QualitativeConfig, relative_to: str | Path) -> dict[str, Any]:
    """Replay ``case`` with each of ``checkpoints`` ({"before": dir, "after": dir}) and write its files.

    Returns:
        ``case`` plus ``{"replay_collided": {label: bool}, "replay_matches": bool, "files": {"strip": path,
        "<label>_gif": path, ...}}`` with paths relative to ``relative_to`` (the report directory).
    """
    import imageio
    from PIL import Image

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = f"{case['kind']}-{case['scenario']}-seed{case['seed']}"
    replays = {label: replay_with_evidence(path, case["scenario"], case["seed"], difficulty, duration, label,
                                           config.scale) for label, path in checkpoints.items()}
    files: dict[str, str] = {}
    if config.gif:
        for label, replay in replays.items():
            path = out_dir / f"{stem}-{label}.gif"
            imageio.mimsave(path, replay["frames"], duration=500, loop=0)  # 500 ms: one frame per decision
            files[f"{label}_gif"] = str(path.relative_to(relative_to))
    columns = []
    for replay in replays.values():  # one column per policy, time running down, so a row compares one moment
        frames = replay["frames"]
        picks = np.unique(np.linspace(0, len(frames) - 1, config.strip_frames).round().astype(int))
        columns.append(np.concatenate([np.pad(frames[i], ((0, 4), (0, 0), (0, 0)), constant_values=255)
                                       for i in picks], axis=0))
    height = max(c.shape[0] for c in columns)
    columns = [np.pad(c, ((0, height - c.shape[0]), (0, 4), (0, 0)), constant_values=255) for c in columns]
    strip = out_dir / f"{stem}-strip.png"
    Image.fromarray(np.concatenate(columns, axis=1)).save(strip, optimize=True)
    files["strip"] = str(strip.relative_to(relative_to))
    collided = {label: r["collided"] for label, r in replays.items()}
    expected = {"before": case["before_collided"], "after": case["after_collided"]}
    return {**case, "replay_collided": collided,
            "replay_matches": all(collided[k] == expected[k] for k in collided if k in expected),
            "steps": {label: len(r["frames"]) - 1 for label, r in replays.items()}, "files": files}
