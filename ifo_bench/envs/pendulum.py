"""Cart-pole tasks: InvertedPendulumSwingup and InvertedDoublePendulum.

Both are our own implementation of the PyBullet tasks the GAIfO paper used, and match
``pybullet-envs-gymnasium`` 0.6.0 step for step (see ``tests/test_differential.py``).
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
import pybullet

from ifo_bench.envs.bullet_env import BulletEnv
from ifo_bench.envs.camera import SideCamera
from ifo_bench.envs.robot import MJCFRobot, disable_motor


class _CartPoleEnv(BulletEnv):
    """Shared by the cart-pole tasks: a slider-driven cart on a rail, one physics step per env step."""

    timestep: ClassVar[float] = 0.0165
    frame_skip: ClassVar[int] = 1
    slider_gear: ClassVar[float]
    pole_joints: ClassVar[tuple[str, ...]]

    def _on_robot_loaded(self, robot: MJCFRobot) -> None:
        self._body = robot.main_body
        self._slider = robot.joints["slider"].index
        self._hinges = [robot.joints[name].index for name in self.pole_joints]
        self._state_joints = [self._slider, *self._hinges]

    def _load_image_props(self) -> None:
        # The double pendulum's MJCF has a large floor plane 3 m below the rail: it is slow
        # to rasterize and tells the policy nothing, so images leave it out.
        assert self._robot is not None  # loaded before its image props
        floor = self._robot.links.get("floor")
        if floor is not None:
            self._p.changeVisualShape(floor[0], floor[1], rgbaColor=[1, 1, 1, 0])

    def _set_pole_angles(self, angles) -> None:
        for joint, angle in zip(self._hinges, angles, strict=True):
            self._p.resetJointState(self._body, joint, targetValue=float(angle), targetVelocity=0)
            disable_motor(self._p, self._body, joint)
        for joint in self._hinges:
            self._p.setJointMotorControl2(self._body, joint, pybullet.TORQUE_CONTROL, force=0)

    def _apply_action(self, action: np.ndarray) -> None:
        force = self.slider_gear * min(max(float(action[0]), -1.0), 1.0)
        self._set_torques(self._body, [self._slider], [force])

    def _joint_states(self) -> list[tuple[float, float]]:
        return [s[:2] for s in self._get_joint_states(self._body, self._state_joints)]

    def _cart_x(self) -> float:
        """The cart's x: the slider's position on the rail, which lies at x = 0 (what a camera
        that follows the cart centres on)."""
        return float(self._joint_states()[0][0])

    def _diagnostics(self, state: np.ndarray) -> dict[str, float]:
        return {"x_position": float(state[0])}


class InvertedPendulumSwingupEnv(_CartPoleEnv):
    """``IfO/InvertedPendulumSwingup-v0``: swing a pole up and balance it.

    ## Description
    A cart slides on a rail with a pole hinged on it; the pole starts hanging down. The
    goal is to swing it up by pushing the cart and keep it upright. PyBullet's
    ``InvertedPendulumSwingupBulletEnv``, as in the GAIfO paper.

    ## Action Space
    ``Box(-1, 1, (1,), float32)``, clipped to [-1, 1] and scaled to a force (joints and
    bodies as named in the task's MJCF file, ``inverted_pendulum.xml``):

    | Num | Action            | Control Min | Control Max | Name (in XML) | Joint | Type (Unit)       |
    |-----|-------------------|-------------|-------------|---------------|-------|-------------------|
    | 0   | force on the cart | -1          | 1           | slider        | slide | force (100 × a N) |

    ## Observation Space
    ``Box(-inf, inf, (5,), float32)``:

    | Num | Observation                       | Min  | Max | Name (in XML) | Joint | Type (Unit)           |
    |-----|-----------------------------------|------|-----|---------------|-------|-----------------------|
    | 0   | cart position along the rail      | -inf | inf | slider        | slide | position (m)          |
    | 1   | cart velocity                     | -inf | inf | slider        | slide | velocity (m/s)        |
    | 2   | cos θ of the pole (θ = 0 upright) | -1   | 1   | hinge         | hinge | unitless              |
    | 3   | sin θ of the pole                 | -1   | 1   | hinge         | hinge | unitless              |
    | 4   | pole angular velocity θ̇          | -inf | inf | hinge         | hinge | ang. velocity (rad/s) |

    ## Rewards
    ``cos θ`` per step (``info["reward_upright"]``): 1 upright, -1 hanging down.

    ## Starting State
    The pole hangs at ``θ = 3.1415 + U(-0.1, 0.1)`` (3.1415, not π, as in the original),
    at rest; the cart is where the simulator state saved after the first reset has it.

    ## Episode End
    Never terminates; truncated at 1000 steps (the registry's ``max_episode_steps``).

    ## Info
    ``reset`` and ``step``: ``x_position`` (cart), ``pole_angle`` (θ, rad); ``step`` adds
    the reward term.

    ## Pixel Observation Space
    With ``obs_type="pixels"`` (``IfO/InvertedPendulumSwingup-pixels-v0``) the observation is what the GAIfO
    paper's visual agents see: the last ``frame_stack`` grayscale ``frame_size`` x
    ``frame_size`` images of a side camera, ``Box(0, 255, (4, 64, 64), uint8)`` by default,
    newest last; after ``reset`` every slot holds the first frame. The low-dimensional
    state is then in ``info["state"]`` (for debugging and scoring only).

    ## Arguments
    ``gym.make("IfO/InvertedPendulumSwingup-v0", **kwargs)`` passes these to the constructor:

    | Parameter       | Type          | Default   | Description                                             |
    |-----------------|---------------|-----------|---------------------------------------------------------|
    | `obs_type`      | str           | `"state"` | `"state"` or `"pixels"` (the registered ids set it)     |
    | `render_mode`   | str or None   | `None`    | `"rgb_array"`: `render()` returns an RGB image          |
    | `frame_size`    | int           | `64`      | side of a pixel observation's square frames             |
    | `frame_stack`   | int           | `4`       | frames per pixel observation                            |
    | `render_width`  | int           | `320`     | width of `render()`'s image                             |
    | `render_height` | int           | `240`     | height of `render()`'s image                            |

    ## Version History
    * v0: PyBullet's ``InvertedPendulumSwingupBulletEnv-v0`` of ``pybullet-envs-gymnasium`` 0.6.0, step for step (tested
      in ``tests/test_differential.py``), on Gymnasium 1.x, with the pixel variant.
    """

    mjcf_file = "inverted_pendulum.xml"
    state_dim = 5
    action_dim = 1
    slider_gear = 100.0
    pole_joints = ("hinge",)
    camera = SideCamera(target=(0.0, 0.0, 0.0), distance=2.7, pitch=0.0)

    return_bounds = (-1000.0, 1000.0)  # the reward is cos(angle), in [-1, 1]

    def _reset_robot(self) -> None:
        self._set_pole_angles([3.1415 + self.np_random.uniform(low=-0.1, high=0.1)])

    def _compute_state(self) -> np.ndarray:
        (x, vx), (theta, theta_dot) = self._joint_states()
        self._theta = theta
        return np.array([x, vx, math.cos(theta), math.sin(theta), theta_dot], dtype=np.float32)

    def _diagnostics(self, state: np.ndarray) -> dict[str, float]:
        return {**super()._diagnostics(state), "pole_angle": float(self._theta)}

    def _reward(self, state, action):
        upright = math.cos(self._theta)
        return upright, False, {"reward_upright": upright}


class InvertedDoublePendulumEnv(_CartPoleEnv):
    """``IfO/InvertedDoublePendulum-v0``: balance two stacked poles on a cart.

    ## Description
    A cart on a rail carries a pole with a second pole hinged on its top; both start near
    upright. The goal is to keep them up by pushing the cart. PyBullet's
    ``InvertedDoublePendulumBulletEnv``, as in the GAIfO paper.

    ## Action Space
    ``Box(-1, 1, (1,), float32)``, clipped to [-1, 1] and scaled to a force (joints and
    bodies as named in the task's MJCF file, ``inverted_double_pendulum.xml``):

    | Num | Action            | Control Min | Control Max | Name (in XML) | Joint | Type (Unit)       |
    |-----|-------------------|-------------|-------------|---------------|-------|-------------------|
    | 0   | force on the cart | -1          | 1           | slider        | slide | force (200 × a N) |

    ## Observation Space
    ``Box(-inf, inf, (9,), float32)``:

    | Num | Observation                         | Min  | Max | Name (in XML) | Joint | Type (Unit)           |
    |-----|-------------------------------------|------|-----|---------------|-------|-----------------------|
    | 0   | cart position along the rail        | -inf | inf | slider        | slide | position (m)          |
    | 1   | cart velocity                       | -inf | inf | slider        | slide | velocity (m/s)        |
    | 2   | x of pole 2's centre of mass        | -inf | inf | pole2         | -     | position (m)          |
    | 3   | cos of hinge 1's angle (0: upright) | -1   | 1   | hinge         | hinge | unitless              |
    | 4   | sin of hinge 1's angle              | -1   | 1   | hinge         | hinge | unitless              |
    | 5   | hinge 1's angular velocity          | -inf | inf | hinge         | hinge | ang. velocity (rad/s) |
    | 6   | cos of hinge 2's angle (to pole 1)  | -1   | 1   | hinge2        | hinge | unitless              |
    | 7   | sin of hinge 2's angle              | -1   | 1   | hinge2        | hinge | unitless              |
    | 8   | hinge 2's angular velocity          | -inf | inf | hinge2        | hinge | ang. velocity (rad/s) |

    ## Rewards
    ``reward_alive`` (+10 per step) plus ``reward_distance``, minus
    ``0.01 x² + (z + 0.3 - 2)²`` of the second pole's centre of mass, plus
    ``reward_velocity`` (always 0, as in the original). Kept from the original: the
    "tip" is that centre of mass plus 0.3, and the target height 2 is above the reachable
    1.2, so the distance penalty never vanishes.

    ## Starting State
    Both hinge angles ``U(-0.1, 0.1)``, at rest; the cart where the simulator state saved
    after the first reset has it.

    ## Episode End
    Terminates when the tip drops to ``z + 0.3 <= 1``; truncated at 1000 steps.

    ## Info
    ``reset`` and ``step``: ``x_position`` (cart), ``tip_x`` and ``tip_z`` (the tip as the
    reward sees it); ``step`` adds the reward terms.

    ## Pixel Observation Space
    With ``obs_type="pixels"`` (``IfO/InvertedDoublePendulum-pixels-v1``) the observation is what the GAIfO
    paper's visual agents see: the last ``frame_stack`` grayscale ``frame_size`` x
    ``frame_size`` images of a side camera, ``Box(0, 255, (4, 64, 64), uint8)`` by default,
    newest last; after ``reset`` every slot holds the first frame. The low-dimensional
    state is then in ``info["state"]`` (for debugging and scoring only).

    ## Arguments
    ``gym.make("IfO/InvertedDoublePendulum-v0", **kwargs)`` passes these to the constructor:

    | Parameter       | Type          | Default   | Description                                             |
    |-----------------|---------------|-----------|---------------------------------------------------------|
    | `obs_type`      | str           | `"state"` | `"state"` or `"pixels"` (the registered ids set it)     |
    | `render_mode`   | str or None   | `None`    | `"rgb_array"`: `render()` returns an RGB image          |
    | `frame_size`    | int           | `64`      | side of a pixel observation's square frames             |
    | `frame_stack`   | int           | `4`       | frames per pixel observation                            |
    | `render_width`  | int           | `320`     | width of `render()`'s image                             |
    | `render_height` | int           | `240`     | height of `render()`'s image                            |

    ## Version History
    * v0: PyBullet's ``InvertedDoublePendulumBulletEnv-v0`` of ``pybullet-envs-gymnasium`` 0.6.0, step for step (tested
      in ``tests/test_differential.py``), on Gymnasium 1.x, with the pixel variant.
    * pixels-v1 (:class:`InvertedDoublePendulumFollowingEnv`): the pixel variant's camera follows the cart, closer,
      with posts under the rail; the task is otherwise v0's.
    """

    mjcf_file = "inverted_double_pendulum.xml"
    state_dim = 9
    # at most the alive bonus 10 a step, less a non-negative distance penalty; the penalty
    # grows with the cart's distance, so the floor is a generous -100 a step
    return_bounds = (-100_000.0, 10_000.0)
    action_dim = 1
    slider_gear = 200.0
    pole_joints = ("hinge", "hinge2")
    camera = SideCamera(target=(0.0, 0.0, 0.5), distance=2.7, pitch=0.0)

    def _on_robot_loaded(self, robot: MJCFRobot) -> None:
        super()._on_robot_loaded(robot)
        self._pole2 = robot.links["pole2"][1]

    def _reset_robot(self) -> None:
        self._set_pole_angles(self.np_random.uniform(low=-0.1, high=0.1, size=[2]))

    def _compute_state(self) -> np.ndarray:
        (x, vx), (theta, theta_dot), (gamma, gamma_dot) = self._joint_states()
        self._tip_x, _, self._tip_z = self._get_link_states(self._body, [self._pole2])[0][0]
        return np.array(
            [
                x,
                vx,
                self._tip_x,
                math.cos(theta),
                math.sin(theta),
                theta_dot,
                math.cos(gamma),
                math.sin(gamma),
                gamma_dot,
            ],
            dtype=np.float32,
        )

    def _diagnostics(self, state: np.ndarray) -> dict[str, float]:
        return {**super()._diagnostics(state), "tip_x": float(self._tip_x), "tip_z": float(self._tip_z + 0.3)}

    def _reward(self, state, action):
        distance_penalty = 0.01 * self._tip_x**2 + (self._tip_z + 0.3 - 2) ** 2
        terms = {"reward_alive": 10.0, "reward_distance": -distance_penalty, "reward_velocity": -0.0}
        reward = sum(terms.values())
        return reward, bool(self._tip_z + 0.3 <= 1), terms


#: Visual-only posts under the rail in the double pendulum's pixels-v1 view, as (x, height) in
#: m: one every 0.5 m of the rail (the cart keeps to x in [-1, 1]), each of another height, so
#: the two or three that a frame shows tell where along the rail the cart is. The tallest ends
#: 0.21 m under the rail, inside the frame.
RAIL_MARKERS: tuple[tuple[float, float], ...] = ((-1.0, 0.04), (-0.5, 0.07), (0.0, 0.10), (0.5, 0.13), (1.0, 0.16))


def add_rail_markers(client) -> None:
    """Load the :data:`RAIL_MARKERS` posts into a cart-pole scene (bodies with no mass and no
    collision shape: seen in images, absent from the physics)."""
    for x, height in RAIL_MARKERS:
        shape = client.createVisualShape(pybullet.GEOM_BOX, halfExtents=[0.02, 0.02, height / 2],
                                         rgbaColor=[0.2, 0.2, 0.2, 1])
        client.createMultiBody(baseMass=0, baseVisualShapeIndex=shape, basePosition=[x, 0, -0.05 - height / 2])


class InvertedDoublePendulumFollowingEnv(InvertedDoublePendulumEnv):
    """``IfO/InvertedDoublePendulum-pixels-v1``: the double pendulum seen by a camera that follows the cart.

    The task of ``IfO/InvertedDoublePendulum-v0`` (the same physics, reward, starting state and
    end; the low-dim state is in ``info["state"]``), seen as the walkers are: a side camera 1.3 m
    away that travels with the cart, and posts of five heights under the rail
    (:data:`RAIL_MARKERS`; no mass and no collision shape, so the physics is untouched) that
    show where along the rail it is. v0's fixed camera 2.7 m away draws 4.9 cm a pixel: the
    second pole's angle (the expert holds it within 0.9°) moves its top by a fifth of a pixel,
    and a 4-frame stack (50 ms) shows a tenth of a pixel of the expert's motion; an expert-taught
    policy (DAgger) could not balance from those frames (0.007-0.034) and balances from these
    (0.55 at its tenth round; ``scripts/pixel_probe.py``, docs/tasks.md).

    ## Version History
    * pixels-v1: this view. pixels-v0 (the fixed camera) stays registered for the rows made on it.
    """

    camera = SideCamera(target=(0.0, 0.0, 0.5), distance=1.3, pitch=0.0, follow_x=True)

    def _load_image_props(self) -> None:
        super()._load_image_props()
        add_rail_markers(self._p)

    def _prepare_render(self) -> float:
        return self._cart_x()
