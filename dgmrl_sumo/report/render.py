"""`render`: one episode of a policy as an animated GIF of the whole network (top-down, north up)."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.files import atomic_file, check_writable
from dgmrl_sumo.core.paths import display
from dgmrl_sumo.envs.driving_env import DrivingEnv
from dgmrl_sumo.rollout.episodes import make_policy

FRAME_MS = 100  # one 0.1 s simulation step per frame: real time


def _load_policy(policy: str | None, run: str | None):
    if run is None:
        return make_policy(policy or "expert")
    if not Path(run).is_dir():
        raise UserInputError(f"{display(run)}: no such run folder (--run)")
    return make_policy({"run": str(run)})


def _caption(frame: np.ndarray, text: str) -> np.ndarray:
    from PIL import Image, ImageDraw  # deferred: only for videos

    img = Image.fromarray(frame)
    ImageDraw.Draw(img).text((4, 2), text, fill=(255, 255, 0))
    return np.asarray(img)


def write_gif(frames: list[np.ndarray], out: str | os.PathLike, frame_ms: int = FRAME_MS) -> Path:
    """Write RGB frames (H, W, 3) uint8 as a looping GIF, atomically (temporary file + rename)."""
    from PIL import Image  # deferred: only for videos

    if not frames:
        raise ValueError("no frames to write")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    # one shared palette keeps colours stable across frames and the file small
    images = [Image.fromarray(f, "RGB") for f in frames]
    palette = images[0].quantize(colors=64, method=Image.Quantize.MEDIANCUT)
    paletted = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
    with atomic_file(out) as fh:
        paletted[0].save(fh, format="GIF", save_all=True, append_images=paletted[1:], duration=frame_ms,
                         loop=0, optimize=False)
    return out


def render_episode(scenario: str = "left_turn", policy: str | None = "expert", run: str | None = None,
                   out: str | os.PathLike = "episode.gif", seed: int = 0, split: str = "test",
                   max_steps: int | None = None) -> Path:
    """Run one episode of `policy` (a reference driver name) or of the trained policy in `run`, and
    write it as an animated GIF to `out`; returns the path written.

    The caption of each frame gives the step, the ego's speed and, on the last frame, the outcome.
    """

    if not str(out).lower().endswith(".gif"):
        raise UserInputError(f"--out {out}: must be a .gif file")
    check_writable(out, "--out")
    pol = _load_policy(policy, run)
    env_kwargs = dict(getattr(pol, "env_kwargs", {}) or {})
    env = DrivingEnv(scenario, split=split, max_steps=max_steps, render_mode="rgb_array", **env_kwargs)
    try:
        obs, info = env.reset(seed=seed)
        pol.reset(seed)
        frames = [_caption(env.render(), f"{scenario} seed {seed} step 0")]
        steps, outcome = 0, ""
        while True:
            obs, reward, terminated, truncated, info = env.step(pol.act(obs))
            steps += 1
            if terminated or truncated:
                outcome = ("goal" if info.get("is_success") else "collision" if info.get("collision")
                           else "timeout")
            speed = float(env.states.speed[0]) if env.states is not None else 0.0
            text = f"{scenario} seed {seed} step {steps} speed {speed:4.1f} m/s" + (f"  {outcome}" if outcome else "")
            frames.append(_caption(env.render(), text))
            if terminated or truncated:
                break
    finally:
        env.close()
    return write_gif(frames, out)


def main_render(args) -> int:
    path = render_episode(scenario=args.scenario, policy=args.policy, run=args.run, out=args.out,
                          seed=args.seed, split=args.split, max_steps=args.max_steps)
    print(f"wrote {path}")
    return 0
