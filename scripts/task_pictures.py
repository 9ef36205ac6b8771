"""The README's task pictures: what each task looks like to a person (the RGB render) and to
a pixel agent (the 4-frame 64x64 grayscale stack), at one moment of an expert episode.

    python scripts/task_pictures.py        # -> docs/images/<Task>.png

Deterministic: the frozen expert acts from reset seed 0 for a fixed number of steps.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
from PIL import Image

import ifo_bench

OUT = Path(__file__).resolve().parents[1] / "docs" / "images"
#: Steps into the episode at which the picture is taken (mid-motion, not the still start).
STEPS = {"InvertedPendulumSwingup": 120, "InvertedDoublePendulum": 40, "Hopper": 60, "Walker2D": 60}
SCALE = 2  # each 64x64 frame drawn at 128x128


def picture(task: str) -> Image.Image:
    """The RGB frame (320x240) with the pixel observation's four frames beside it."""
    expert = ifo_bench.load_expert(ifo_bench.get_env_id(task))
    env = gym.make(ifo_bench.get_env_id(task, "pixels"), render_mode="rgb_array")
    frames, info = env.reset(seed=0)
    for _ in range(STEPS[task]):
        frames, _, terminated, _, info = env.step(expert(info["state"]))
        if terminated:
            break
    rgb = env.render()
    env.close()
    side = 64 * SCALE
    stack = np.full((2 * side + 8, 2 * side + 8), 255, dtype=np.uint8)
    for k, frame in enumerate(frames):  # oldest top left, newest bottom right
        row, col = divmod(k, 2)
        big = np.kron(frame, np.ones((SCALE, SCALE), dtype=np.uint8))
        stack[row * (side + 8):row * (side + 8) + side, col * (side + 8):col * (side + 8) + side] = big
    canvas = Image.new("RGB", (rgb.shape[1] + 12 + stack.shape[1], max(rgb.shape[0], stack.shape[0])), "white")
    canvas.paste(Image.fromarray(rgb), (0, 0))
    canvas.paste(Image.fromarray(stack).convert("RGB"), (rgb.shape[1] + 12, 0))
    return canvas


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    for task in ifo_bench.TASKS:
        path = OUT / f"{task}.png"
        picture(task).save(path, optimize=True)
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
