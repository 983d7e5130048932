"""Recording human demonstrations with the keyboard (optional: needs pygame and a display).

    pip install -e '.[human]'
    python -m dgmrl_sumo demos --scenario left_turn --driver human --episodes 10

Up/down arrows raise/lower the target speed by 1 m/s, left/right request a lane change, Esc stops.
The window shows the env's top-down picture at 10 steps per second (real time). Only successful
episodes are kept, in the same file format as the expert's demonstrations.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from dgmrl_sumo.buffers.demos import save_demos
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.envs.driving_env import DrivingEnv
from dgmrl_sumo.envs.spec import MAX_SPEED, controls_to_action, newest_frames

SPEED_STEP = 1.0


def _pygame():
    try:
        import pygame  # deferred: an optional dependency, only for human demonstrations
    except ImportError:
        raise UserInputError("--driver human: needs pygame (pip install -e '.[human]')") from None
    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY") \
            and os.environ.get("SDL_VIDEODRIVER") != "dummy":
        raise UserInputError("--driver human: needs a display (DISPLAY is not set)")
    return pygame


def record_human_demos(scenario: str, episodes: int, out: Path, seed: int = 0) -> dict:
    """Drive `episodes` episodes by keyboard; keep the successful ones as demonstrations."""

    pygame = _pygame()
    env = DrivingEnv(scenario, split="train", render_mode="rgb_array")
    pygame.init()
    clock = pygame.time.Clock()
    screen = None
    kept, attempts, quit_requested = [], 0, False
    while len(kept) < episodes and not quit_requested:
        obs, _ = env.reset(seed=seed + attempts)
        attempts += 1
        steps = {"bev": [], "node_features": [], "adjacency": [], "node_mask": [], "actions": []}
        speed, done, info = 5.0, False, {}
        while not done:
            lane = 0
            for event in pygame.event.get():
                if event.type == pygame.QUIT or (event.type == pygame.KEYDOWN and event.key == pygame.K_ESCAPE):
                    quit_requested = True
                elif event.type == pygame.KEYDOWN:
                    if event.key == pygame.K_UP:
                        speed = min(MAX_SPEED, speed + SPEED_STEP)
                    elif event.key == pygame.K_DOWN:
                        speed = max(0.0, speed - SPEED_STEP)
                    elif event.key == pygame.K_LEFT:
                        lane = 1
                    elif event.key == pygame.K_RIGHT:
                        lane = -1
            if quit_requested:
                break
            action = controls_to_action(speed, lane)
            for k, v in newest_frames(obs).items():
                steps[k].append(v)
            steps["actions"].append(action)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            frame = env.render()
            if frame is not None:
                if screen is None:
                    screen = pygame.display.set_mode((frame.shape[1], frame.shape[0]))
                screen.blit(pygame.surfarray.make_surface(np.swapaxes(frame, 0, 1)), (0, 0))
                pygame.display.flip()
            clock.tick(10)
        if info.get("is_success"):
            kept.append(steps)
    pygame.quit()
    if not kept:
        raise UserInputError("--driver human: no successful episode was recorded, nothing written")
    meta = {"scenario": scenario, "driver": "human", "episodes": len(kept), "attempts": attempts, "seed": seed}
    save_demos(out, kept, meta)
    return {**meta, "transitions": int(sum(len(ep["actions"]) for ep in kept)), "path": str(out)}
