"""scripts/inverse_probe.py, issue 25's diagnostic of BCO's inverse model on frames: each
measurement on a small sample."""

import numpy as np

import ifo_bench
from scripts_loader import load_script

inverse_probe = load_script("inverse_probe")


def test_the_inverse_model_on_low_dim_states_learns_below_the_actions_variance():
    transitions = inverse_probe.explore("IfO/InvertedPendulumSwingup-v0", 3000, seed=100)
    errors, variance = inverse_probe.held_out_errors("InvertedPendulumSwingup", "state", transitions, 12, 100)
    assert len(errors) == 12 and 0.3 < variance < 0.37  # uniform actions on [-1, 1]: 1/3
    assert errors[-1] < 0.8 * variance


def test_a_pixel_steps_action_moves_some_pixels_of_the_next_frame():
    footprints = inverse_probe.action_footprint(ifo_bench.get_env_id("InvertedPendulumSwingup", "pixels"), 100,
                                                starts=2, warm_up=5)
    assert len(footprints) == 2 and all(0 < n < 64 * 64 and 0 < most <= 255 for n, most in footprints)


def test_the_second_difference_ridge_gives_one_held_out_error_per_penalty():
    transitions = inverse_probe.explore(ifo_bench.get_env_id("InvertedPendulumSwingup", "pixels"), 200, seed=100)
    errors = inverse_probe.second_difference_ridge(transitions, (1.0, 10.0))
    assert list(errors) == [1.0, 10.0] and all(np.isfinite(e) and e > 0 for e in errors.values())
