"""Golden reset frames of the pixel tasks: what each task shows after ``reset(seed=0)``.

``tests/golden_frames.json`` pins, for each pixel id of every version (:data:`PIXEL_IDS`: a
retired one's rows still stand for what it showed), the sha256 of its first observation (the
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
from ifo_bench.envs.registration import ALL_ENV_IDS, obs_type_of

GOLDEN = Path(__file__).with_name("golden_frames.json")
SEED = 0
PIXEL_IDS = [env_id for env_id in ALL_ENV_IDS if obs_type_of(env_id) == "pixels"]


def frame_digests(env_id: str) -> dict[str, str]:
    """sha256 of pixel id ``env_id``'s observation and RGB render right after ``reset(seed=SEED)``."""
    env = ifo_bench.make(env_id, render_mode="rgb_array")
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
    GOLDEN.write_text(json.dumps({env_id: frame_digests(env_id) for env_id in PIXEL_IDS}, indent=1) + "\n")
    print(f"wrote {GOLDEN}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
