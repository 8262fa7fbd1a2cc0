"""The report's pictures: a readable ego-centred view (cars tens of pixels, not a few), the plan and ELAI's
numbered top-k drawn on it, before | after composed side by side with legible α labels, all-zero panels left
out, and closed-loop tables that lead with the failure rate."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import focalad_rl.envs  # noqa: F401  (registers the focalad/* ids)
from focalad_rl.envs.render import ADVERSARY_COLOR, EGO_COLOR, PLAN_COLOR, EgoView, ego_view, font
from focalad_rl.metrics.episode_metrics import closed_loop_table
from focalad_rl.metrics.table import format_closed_loop_table
from focalad_rl.report.figures import empty_panel, increase_rate_figure
from focalad_rl.report.overlay import LINK_COLOR, DrawnLink, StepEvidence, draw_evidence
from focalad_rl.report.qualitative import compose_frame
from focalad_rl.scene import world_to_ego

VIEW = EgoView(pixels_per_m=7.0, ahead_m=65.0, behind_m=20.0, side_m=15.0)


@pytest.fixture(scope="module")
def cut_in():
    """cut-in seed 500000 right after reset: the adversary is one lane over, ~14 m ahead of the ego."""
    env = gym.make("focalad/cut-in-v0", config={"duration": 2.0})
    env.reset(seed=500000)
    yield env
    env.close()


def _mask(frame: np.ndarray, colour) -> np.ndarray:
    return np.abs(frame.astype(int) - np.array(colour)).sum(axis=-1) < 40


def test_ego_view_is_ego_centred_and_cars_are_readable(cut_in):
    frame = ego_view(cut_in, VIEW).finish()
    assert frame.shape == (595, 210, 3)  # (65 + 20) m x 30 m at 7 px/m
    rows, cols = np.nonzero(_mask(frame, EGO_COLOR))
    length, width = rows.max() - rows.min() + 1, cols.max() - cols.min() + 1
    assert 31 <= length <= 38 and 11 <= width <= 17, "a 5 m x 2 m car is ~35 x 14 px (was ~12 x 5 px)"
    assert abs((rows.min() + rows.max()) / 2 - 65 * 7) <= 2, "the ego sits 65 m below the top edge"
    red_rows, red_cols = np.nonzero(_mask(frame, ADVERSARY_COLOR))
    assert len(red_rows) > 300, "the adversary is drawn"
    ego, adversary = (next(v for v in cut_in.unwrapped.road.vehicles if v.role == r) for r in ("ego", "adversary"))
    ahead = float(adversary.position[0] - ego.position[0])
    assert abs((rows.mean() - red_rows.mean()) / 7 - ahead) < 0.5, "pixels are metres x 7, road up"
    right = float(adversary.position[1] - ego.position[1])  # world y points to the right-hand lanes
    assert abs((red_cols.mean() - cols.mean()) / 7 - right) < 0.5


def test_plan_and_numbered_links_are_drawn_in_world_position(cut_in):
    base = cut_in.unwrapped
    ego = base.vehicle
    adversary = next(v for v in base.road.vehicles if v.role == "adversary")
    far = ego.position + np.array([150.0, 0.0])  # out of view: its badge stays on the top edge
    agents, _ = world_to_ego(np.stack([adversary.position, far]), np.zeros(2), ego.position, ego.heading)
    plan = np.stack([np.arange(1, 7) * 5.0, np.zeros(6)], axis=-1)
    evidence = StepEvidence(ego_xy=np.asarray(ego.position), ego_heading=float(ego.heading), plan=plan,
                            agent_xy=agents, agent_present=np.array([True, True]),
                            motion=np.repeat(agents[:, None], 12, axis=1), links=((0, 0.6), (1, 0.3)))
    canvas = ego_view(cut_in, VIEW)
    links = draw_evidence(canvas, evidence)
    assert [(link.rank, link.alpha, link.role) for link in links] == [(1, 0.6, "adversary"), (2, 0.3, "?")]
    assert links[0].ahead_m == pytest.approx(adversary.position[0] - ego.position[0], abs=1e-6)
    frame = canvas.finish()
    blue_rows, _ = np.nonzero(_mask(frame, PLAN_COLOR))
    assert blue_rows.min() < 65 * 7 - 25 * 7, "the 30 m plan runs up from the ego"
    assert _mask(frame, LINK_COLOR).sum() > 200, "the amber link is drawn"
    top = frame[:24]  # the far car's badge: a white disc held on the top edge
    assert (top.min(axis=-1) > 245).sum() > 50


def test_side_by_side_frame_with_legible_alpha_labels(cut_in):
    canvas = ego_view(cut_in, VIEW)
    frame = canvas.finish()
    replay = {"frames": [frame, frame], "speeds": [25.0, 24.0], "links": [[DrawnLink(1, 0.42, "adversary", 14.0)],
                                                                          []],
              "ending": "collision", "end_time": 0.5, "failed": True}
    case = {"scenario": "cut-in", "seed": 500000}
    both = compose_frame(case, {"before": replay, "after": dict(replay, ending="time limit", failed=False)}, 0)
    assert both.shape[1] == 2 * 210 + 10 + 2 * 6 and both.shape[0] > 595 + 80
    footer = both[48 + 595:]
    assert (footer.min(axis=-1) < 80).sum() > 100, "the α list is printed under each view"
    ended = compose_frame(case, {"before": replay}, 5)  # past its end: holds the last frame, says how it ended
    assert (np.abs(ended[20:46].astype(int) - (190, 0, 0)).sum(axis=-1) < 60).sum() > 20
    label = font(11)
    assert label.getname()[0] == "DejaVu Sans" and label.getbbox("α")[2] > 3, "a real font with Greek"


def test_all_zero_increase_rate_panel_is_not_drawn(tmp_path):
    zero = {"before": {"nominal": 0.0, "adversarial": 0.0, "factor": None},
            "after": {"nominal": 0.0, "adversarial": None, "factor": None}}
    assert empty_panel(zero)
    assert increase_rate_figure({"open_loop": zero}, tmp_path / "ir.png") is None
    assert not (tmp_path / "ir.png").exists()
    some = {"before": {"nominal": 0.2, "adversarial": 0.6, "factor": 3.0}}
    assert increase_rate_figure({"open_loop": zero, "closed_loop": some}, tmp_path / "ir.png").is_file()


def test_closed_loop_table_leads_with_failure_and_shows_off_road():
    def episode(seed: int, off_road: bool) -> dict:
        return {"scenario": "merge", "seed": seed, "collided": False, "off_road": off_road,
                "completed": not off_road, "progress_m": 100.0, "route_m": 400.0, "mean_speed": 20.0,
                "traffic_speed": 20.0, "comfort_fraction": 1.0}

    text = format_closed_loop_table(closed_loop_table([episode(i, i < 2) for i in range(4)]))
    header, _, merge = text.splitlines()[:3]
    assert header.startswith("| Scenario | n | Failure (%) [95% CI] | Collision (%) [95% CI] | Off-road (%)")
    cells = [c.strip() for c in merge.strip("|").split("|")]
    assert cells[:2] == ["merge", "4"]
    assert cells[2].startswith("50.0 [") and cells[3].startswith("0.0 [") and cells[4].startswith("50.0 [")
    assert "Failure increase factor (adversarial / nominal): –" in text
