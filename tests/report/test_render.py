"""`render`: an episode as an animated GIF, written atomically."""

import numpy as np
import pytest
from PIL import Image

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.report.render import render_episode

pytestmark = pytest.mark.slow  # renders SUMO episodes (make test-fast leaves it out)


def test_render_episode_writes_an_animated_gif(tmp_path):
    out = tmp_path / "sub" / "episode.gif"
    # SUMO's own driver: no crash can end these 30 steps early
    path = render_episode("left_turn", policy="expert", run=None, out=out, seed=0, split="test", max_steps=30)
    assert path == out and out.is_file()
    assert [p.name for p in out.parent.iterdir()] == ["episode.gif"]  # no temporary file left
    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames == 31  # the reset frame + 30 steps
        frames = []
        for i in (0, 30):
            im.seek(i)
            frames.append(np.asarray(im.convert("RGB")))
    assert frames[0].shape[2] == 3 and not np.array_equal(frames[0], frames[1])  # the ego moved
    red = [np.argwhere(np.all(f == (255, 0, 0), axis=-1)).mean(axis=0) for f in frames]
    assert red[1][1] > red[0][1] + 10  # 3 s east along the main road: the red blob moves right


def test_render_episode_bad_input(tmp_path):
    with pytest.raises(UserInputError, match="policy"):
        render_episode("left_turn", policy="no_such_driver", run=None, out=tmp_path / "a.gif", seed=0,
                       split="test", max_steps=5)
    with pytest.raises(UserInputError, match="gif"):
        render_episode("left_turn", policy="expert", run=None, out=tmp_path / "a.png", seed=0, split="test",
                       max_steps=5)
    with pytest.raises(UserInputError, match="run"):
        render_episode("left_turn", policy=None, run=str(tmp_path / "missing_run"), out=tmp_path / "a.gif",
                       seed=0, split="test", max_steps=5)
    assert not list(tmp_path.iterdir())
