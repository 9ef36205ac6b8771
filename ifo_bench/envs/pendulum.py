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
        floor = self._robot.links.get("floor")
        if floor is not None:
            self._p.changeVisualShape(floor[0], floor[1], rgbaColor=[1, 1, 1, 0])

    def _set_pole_angles(self, angles) -> None:
        for joint, angle in zip(self._hinges, angles):
            self._p.resetJointState(self._body, joint, targetValue=float(angle), targetVelocity=0)
            disable_motor(self._p, self._body, joint)
        for joint in self._hinges:
            self._p.setJointMotorControl2(self._body, joint, pybullet.TORQUE_CONTROL, force=0)

    def _apply_action(self, action: np.ndarray) -> None:
        force = self.slider_gear * min(max(float(action[0]), -1.0), 1.0)
        self._set_torques(self._body, [self._slider], [force])

    def _joint_states(self) -> list[tuple[float, float]]:
        return [s[:2] for s in self._get_joint_states(self._body, self._state_joints)]


class InvertedPendulumSwingupEnv(_CartPoleEnv):
    """Swing a pole up from hanging down and keep it upright by pushing the cart.

    - Observation (5): cart x, cart velocity, cos θ, sin θ, θ̇ (θ = 0 upright).
    - Action (1): force on the cart, ``100 * clip(a, -1, 1)`` N.
    - Reward: ``cos θ`` per step (``info["reward_upright"]``); never terminates, the
      registry truncates at 1000 steps.

    Kept from the reference: the start angle is ``3.1415 + U(-0.1, 0.1)`` (3.1415, not π);
    the cart is not re-centred by the angle reset, its start comes from the simulator state
    saved after the first reset.
    """

    mjcf_file = "inverted_pendulum.xml"
    state_dim = 5
    action_dim = 1
    slider_gear = 100.0
    pole_joints = ("hinge",)
    camera = SideCamera(target=(0.0, 0.0, 0.0), distance=2.7, pitch=0.0)

    def _reset_robot(self) -> None:
        self._set_pole_angles([3.1415 + self.np_random.uniform(low=-0.1, high=0.1)])

    def _compute_state(self) -> np.ndarray:
        (x, vx), (theta, theta_dot) = self._joint_states()
        self._theta = theta
        return np.array([x, vx, math.cos(theta), math.sin(theta), theta_dot], dtype=np.float32)

    def _reward(self, state, action):
        upright = math.cos(self._theta)
        return upright, False, {"reward_upright": upright}


class InvertedDoublePendulumEnv(_CartPoleEnv):
    """Balance two stacked poles upright on a cart.

    - Observation (9): cart x, cart velocity, x of the second pole's centre of mass,
      cos/sin/rate of the first and of the second hinge.
    - Action (1): force on the cart, ``200 * clip(a, -1, 1)`` N.
    - Reward: alive bonus 10 (``reward_alive``) minus a distance penalty
      ``0.01 x² + (z + 0.3 - 2)²`` of the second pole's centre of mass (``reward_distance``);
      the velocity penalty is 0, as in the reference (``reward_velocity``).
    - Terminates when that centre of mass drops to ``z + 0.3 <= 1``.

    Kept from the reference: the "tip" is the second pole's centre of mass plus 0.3, and
    the target height 2 is above the reachable 1.2, so the distance penalty never vanishes.
    """

    mjcf_file = "inverted_double_pendulum.xml"
    state_dim = 9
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

    def _reward(self, state, action):
        distance_penalty = 0.01 * self._tip_x**2 + (self._tip_z + 0.3 - 2) ** 2
        terms = {"reward_alive": 10.0, "reward_distance": -distance_penalty, "reward_velocity": -0.0}
        reward = sum(terms.values())
        return reward, bool(self._tip_z + 0.3 <= 1), terms
