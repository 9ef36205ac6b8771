"""Golden reset frames of the pixel tasks: what each task shows after ``reset(seed=0)``.

``tests/golden_frames.json`` pins the sha256 of each pixel task's first observation (the
4x64x64 uint8 stack) and of its 320x240 RGB render, so that a change of camera, lighting or
resolution cannot pass unnoticed (every other pixel test compares the env with itself). When
the rendering changes on purpose, regenerate the file and say why in the commit:

    python tests/golden_frames.py --update
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

import ifo_bench

GOLDEN = Path(__file__).with_name("golden_frames.json")
SEED = 0


def frame_digests(task: str) -> dict[str, str]:
    """sha256 of ``task``'s pixel observation and RGB render right after ``reset(seed=SEED)``."""
    env = ifo_bench.make(ifo_bench.get_env_id(task, "pixels"), render_mode="rgb_array")
    try:
        obs, _ = env.reset(seed=SEED)
        rgb = env.render()
    finally:
        env.close()
    return {
        "pixels": hashlib.sha256(np.ascontiguousarray(obs).tobytes()).hexdigest(),
        "rgb": hashlib.sha256(np.ascontiguousarray(rgb).tobytes()).hexdigest(),
    }


def main(argv: list[str]) -> int:
    if argv != ["--update"]:
        print(__doc__)
        return 2
    GOLDEN.write_text(json.dumps({task: frame_digests(task) for task in ifo_bench.TASKS}, indent=1) + "\n")
    print(f"wrote {GOLDEN}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
