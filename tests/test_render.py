"""Rendering: real (non-black) frames, the adversary highlighted, a GIF on disk."""

import imageio
import numpy as np

from focalad_rl.envs.render import ADVERSARY_COLOR, EGO_COLOR, record_episode


def test_gif_of_a_scenario_shows_ego_and_adversary(tmp_path):
    path = tmp_path / "cut-in.gif"
    frames = record_episode("focalad/blind-spot-v0", seed=1, policy="constant-velocity", path=path,
                            config={"duration": 2.0})
    assert len(frames) == 5 and frames[0].shape == (240, 800, 3)
    first = frames[0].astype(int)
    assert first.std() > 10, "frames are not blank"
    for colour in (ADVERSARY_COLOR, EGO_COLOR):
        assert (np.abs(first - np.array(colour)).sum(axis=-1) < 30).sum() > 20, f"{colour} drawn"
    assert len(imageio.mimread(path)) == 5
