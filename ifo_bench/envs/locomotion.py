"""Planar walkers on a flat floor: Hopper and Walker2D.

Our own implementation of the PyBullet locomotion tasks the GAIfO paper used; it matches
``pybullet-envs-gymnasium`` 0.6.0 step for step (see ``tests/test_differential.py``).

Each task's spec sheet (observation, action, rewards, episode end) is its class's docstring.

Quirks kept from the reference, on purpose:

- The body x and y used for the progress potential are the mean over the centres of mass
  of all the robot's links *and the floor's origin*, not the torso's position. The floor
  enters that mean only after the very first reset of a fresh env, so the first step of a
  fresh env's first episode has a slightly different progress term.
- Foot contact is read after the observation is built: the contact flags in an
  observation are those of the previous step (all 0 after reset).
- The fall test uses ``clip(z - z0, -5, 5) + z0`` (the clipped observation) for height.
- Initial joint angles are ``U(-0.1, 0.1)`` each, drawn in joint order; the torso's pose
  and all velocities come from the simulator state saved after the first reset.
"""

from __future__ import annotations

import math
import os
from typing import ClassVar

import numpy as np
import pybullet
import pybullet_data

from ifo_bench.envs.bullet_env import BulletEnv
from ifo_bench.envs.camera import SideCamera
from ifo_bench.envs.robot import MJCFRobot, disable_motor

_WALK_TARGET_X = 1e3
_WALK_TARGET_Y = 0.0
# The floor as images show it: dark tiles on a light track, every 2 * _TILE_LENGTH metres.
_TILE_LENGTH = 0.5
_N_TILES = 8
_TRACK_HALF_WIDTH = 0.3


class WalkerEnv(BulletEnv):
    """Shared by Hopper and Walker2D; a subclass names its robot, feet and motor powers."""

    timestep: ClassVar[float] = 0.0165 / 4
    frame_skip: ClassVar[int] = 4
    power: ClassVar[float]
    state_bound = 5.0  # the observation is clipped
    # alive +-1 and small costs a step, and progress, the torso's speed toward the target in
    # m/s: 30 a step is far beyond any gait (the experts average 2.2-2.6)
    return_bounds = (-30_000.0, 30_000.0)
    foot_links: ClassVar[tuple[str, ...]]
    joint_power: ClassVar[dict[str, float]] = {}  # per-joint power coefficient, default 100
    camera = SideCamera(target=(0.0, 0.0, 0.8), distance=2.2, pitch=-10.0, follow_x=True)

    electricity_cost: ClassVar[float] = -2.0
    stall_torque_cost: ClassVar[float] = -0.1
    joints_at_limit_cost: ClassVar[float] = -0.1

    def _load_scene(self) -> None:
        path = os.path.join(pybullet_data.getDataPath(), "plane_stadium.sdf")
        self._floor = self._p.loadSDF(path)[0]
        self._p.changeDynamics(self._floor, -1, lateralFriction=0.8, restitution=0.5)
        self._p.changeVisualShape(self._floor, -1, rgbaColor=[1, 1, 1, 0.8])
        self._floor_in_body_mean = False

    def _on_robot_loaded(self, robot: MJCFRobot) -> None:
        self._body = robot.main_body
        joints = list(robot.joints.values())
        self._joint_ids = [j.index for j in joints]
        self._joint_lower = np.array([j.lower for j in joints])
        self._joint_range = np.array([j.upper - j.lower for j in joints])
        self._torques = self.power * np.array([self.joint_power.get(j.name, 100.0) for j in joints])
        # All links of the robot, torso first (its velocity is read too).
        self._torso = robot.links["torso"][1]
        self._link_ids = [self._torso] + [
            link for body, link in robot.links.values() if body == self._body and link != self._torso
        ]
        self._foot_ids = [robot.links[name][1] for name in self.foot_links]
        self._floor_xyz = self._p.getBasePositionAndOrientation(self._floor)[0]

    def _reset_robot(self) -> None:
        for joint in self._joint_ids:
            self._p.resetJointState(
                self._body, joint, targetValue=self.np_random.uniform(low=-0.1, high=0.1), targetVelocity=0
            )
            disable_motor(self._p, self._body, joint)
        self._feet_contact = np.zeros(len(self.foot_links), dtype=np.float32)
        self._initial_z: float | None = None

    def _after_reset(self, state: np.ndarray) -> None:
        self._potential = self._calc_potential()
        # After the first reset the reference adds the floor to the parts it averages.
        self._floor_in_body_mean = True

    def _apply_action(self, action: np.ndarray) -> None:
        forces = self._torques * np.clip(action, -1.0, 1.0)
        self._set_torques(self._body, self._joint_ids, forces.tolist())

    def _compute_state(self) -> np.ndarray:
        joint_states = self._get_joint_states(self._body, self._joint_ids)
        q = np.array([s[0] for s in joint_states])
        qd = np.array([s[1] for s in joint_states])
        joints = np.empty(2 * len(q), dtype=np.float32)
        joints[0::2] = 2 * (q - self._joint_lower) / self._joint_range - 1.0
        joints[1::2] = 0.1 * qd
        self._joint_speeds = joints[1::2]
        self._joints_at_limit = int(np.count_nonzero(np.abs(joints[0::2]) > 0.99))

        links = self._get_link_states(self._body, self._link_ids, 1)
        torso = links[0]
        xyz = [link[0] for link in links]
        if self._floor_in_body_mean:
            xyz.append(self._floor_xyz)
        body_x = sum(p[0] for p in xyz) / len(xyz)
        body_y = sum(p[1] for p in xyz) / len(xyz)
        z = torso[0][2]
        self._torso_x = torso[0][0]
        self._torso_z = z
        roll, pitch, yaw = pybullet.getEulerFromQuaternion(torso[1])
        self._pitch = pitch
        if self._initial_z is None:
            self._initial_z = z
        target_theta = math.atan2(_WALK_TARGET_Y - body_y, _WALK_TARGET_X - body_x)
        self._walk_target_dist = math.hypot(_WALK_TARGET_Y - body_y, _WALK_TARGET_X - body_x)
        angle_to_target = target_theta - yaw
        sx, sy, sz = torso[6]
        c, s = math.cos(-yaw), math.sin(-yaw)
        vx, vy = c * sx - s * sy, s * sx + c * sy
        more = np.array(
            [
                z - self._initial_z,
                math.sin(angle_to_target),
                math.cos(angle_to_target),
                0.3 * vx,
                0.3 * vy,
                0.3 * sz,
                roll,
                pitch,
            ],
            dtype=np.float32,
        )
        return np.clip(np.concatenate([more, joints, self._feet_contact]), -5, +5)

    def _diagnostics(self, state: np.ndarray) -> dict[str, float]:
        return {"x_position": float(self._torso_x), "z_position": float(self._torso_z), "pitch": float(self._pitch),
                "distance_to_target": float(self._walk_target_dist)}

    def _calc_potential(self) -> float:
        return -self._walk_target_dist / self.dt

    def _reward(self, state, action):
        assert self._initial_z is not None  # set by the first state after a reset
        height = float(state[0]) + self._initial_z
        alive = 1.0 if height > 0.8 and abs(self._pitch) < 1.0 else -1.0
        potential_old = self._potential
        self._potential = self._calc_potential()
        progress = float(self._potential - potential_old)
        self._update_feet_contact()
        # float32 sums divided by the count: numpy's float32 mean, as in the reference; for
        # actions so large that float32 overflows (1e30), float64, so the cost stays finite
        # where the reference gives -inf
        n = len(action)
        if float(np.abs(action).max()) < 1e15:
            electricity = self.electricity_cost * float(np.add.reduce(np.abs(action * self._joint_speeds)) / n)
            electricity += self.stall_torque_cost * float(np.add.reduce(np.square(action)) / n)
        else:
            wide = action.astype(np.float64)
            electricity = self.electricity_cost * float(np.mean(np.abs(wide * self._joint_speeds)))
            electricity += self.stall_torque_cost * float(np.mean(np.square(wide)))
        terms = {
            "reward_alive": alive,
            "reward_progress": progress,
            "reward_electricity": electricity,
            "reward_joints_at_limit": float(self.joints_at_limit_cost * self._joints_at_limit),
            "reward_feet_collision": 0.0,
        }
        # The reference also ends an episode whose observation is not finite.
        terminated = alive < 0 or not np.isfinite(state).all()
        return sum(terms.values()), terminated, terms

    def _update_feet_contact(self) -> None:
        contacts = pybullet.getContactPoints(bodyA=self._body, bodyB=self._floor, physicsClientId=self._p._client)
        touching = {point[3] for point in contacts}
        for i, foot in enumerate(self._foot_ids):
            self._feet_contact[i] = 1.0 if foot in touching else 0.0

    def _load_image_props(self) -> None:
        # The stadium plane is slow to rasterize in software and shows no motion; images
        # show instead a narrow track of tiles, visual only (no collision, no effect on the
        # physics), laid out around the torso so the floor scrolls as the walker advances.
        self._p.changeVisualShape(self._floor, -1, rgbaColor=[1, 1, 1, 0])
        track = self._p.createVisualShape(
            pybullet.GEOM_BOX,
            halfExtents=[_TILE_LENGTH * _N_TILES, _TRACK_HALF_WIDTH, 0.01],
            rgbaColor=[0.75, 0.75, 0.75, 1],
        )
        self._track = self._p.createMultiBody(baseMass=0, baseVisualShapeIndex=track)
        tile = self._p.createVisualShape(
            pybullet.GEOM_BOX, halfExtents=[_TILE_LENGTH / 2, _TRACK_HALF_WIDTH, 0.01], rgbaColor=[0.3, 0.3, 0.3, 1]
        )
        self._tiles = [self._p.createMultiBody(baseMass=0, baseVisualShapeIndex=tile) for _ in range(_N_TILES)]

    def _prepare_render(self) -> float:
        torso_x = pybullet.getLinkStates(
            self._body, [self._torso], computeForwardKinematics=1, physicsClientId=self._p._client
        )[0][0][0]
        first = math.floor(torso_x / (2 * _TILE_LENGTH)) - _N_TILES // 2
        track_x = (first + _N_TILES / 2) * 2 * _TILE_LENGTH
        self._p.resetBasePositionAndOrientation(self._track, [track_x, 0, -0.0105], [0, 0, 0, 1])
        for k, tile_id in enumerate(self._tiles):
            x = (first + k) * 2 * _TILE_LENGTH + _TILE_LENGTH / 2
            self._p.resetBasePositionAndOrientation(tile_id, [x, 0, -0.0095], [0, 0, 0, 1])
        return torso_x


class HopperEnv(WalkerEnv):
    """``IfO/Hopper-v0``: make a one-legged robot hop forward.

    ## Description
    A planar one-legged robot (torso, thigh, leg, foot) on a flat floor; the goal is to
    hop forward (+x) as fast as possible without falling. PyBullet's ``HopperBulletEnv``,
    as in the GAIfO paper; the module docstring lists the original's quirks kept.

    ## Action Space
    ``Box(-1, 1, (3,), float32)``; each entry is clipped to [-1, 1] and scaled to a torque
    (joints and bodies as named in ``hopper.xml``):

    | Num | Action             | Control Min | Control Max | Name (in XML) | Joint | Type (Unit)         |
    |-----|--------------------|-------------|-------------|---------------|-------|---------------------|
    | 0   | thigh joint torque | -1          | 1           | thigh_joint   | hinge | torque (75 × a N·m) |
    | 1   | leg joint torque   | -1          | 1           | leg_joint     | hinge | torque (75 × a N·m) |
    | 2   | foot joint torque  | -1          | 1           | foot_joint    | hinge | torque (75 × a N·m) |

    ## Observation Space
    ``Box(-5, 5, (15,), float32)``: 8 of the torso, 2 per joint, 1 per foot, clipped to ±5 (a
    joint angle is scaled to [-1, 1] between the joint's limits):

    | Num | Observation                         | Min | Max | Name (in XML) | Joint | Type (Unit)               |
    |-----|-------------------------------------|-----|-----|---------------|-------|---------------------------|
    | 0   | torso height above its start        | -5  | 5   | torso         | free  | position (m)              |
    | 1   | sin of the angle to the walk target | -5  | 5   | torso         | free  | unitless                  |
    | 2   | cos of the angle to the walk target | -5  | 5   | torso         | free  | unitless                  |
    | 3   | torso x velocity × 0.3 (yaw frame)  | -5  | 5   | torso         | free  | velocity (0.3 m/s)        |
    | 4   | torso y velocity × 0.3 (yaw frame)  | -5  | 5   | torso         | free  | velocity (0.3 m/s)        |
    | 5   | torso z velocity × 0.3              | -5  | 5   | torso         | free  | velocity (0.3 m/s)        |
    | 6   | torso roll                          | -5  | 5   | torso         | free  | angle (rad)               |
    | 7   | torso pitch                         | -5  | 5   | torso         | free  | angle (rad)               |
    | 8   | thigh joint angle (scaled)          | -5  | 5   | thigh_joint   | hinge | unitless                  |
    | 9   | thigh joint speed × 0.1             | -5  | 5   | thigh_joint   | hinge | ang. velocity (0.1 rad/s) |
    | 10  | leg joint angle (scaled)            | -5  | 5   | leg_joint     | hinge | unitless                  |
    | 11  | leg joint speed × 0.1               | -5  | 5   | leg_joint     | hinge | ang. velocity (0.1 rad/s) |
    | 12  | foot joint angle (scaled)           | -5  | 5   | foot_joint    | hinge | unitless                  |
    | 13  | foot joint speed × 0.1              | -5  | 5   | foot_joint    | hinge | ang. velocity (0.1 rad/s) |
    | 14  | foot on the floor, one step before  | 0   | 1   | foot          | -     | 0 or 1                    |

    ## Rewards
    The sum of five terms, each in ``info``: ``reward_alive`` (+1, or -1 once fallen),
    ``reward_progress`` (the change of the potential ``-distance_to_target / dt``, the walk
    target 1 km ahead on +x), ``reward_electricity`` (``-2 mean|a · joint speed| - 0.1
    mean a²``), ``reward_joints_at_limit`` (-0.1 per joint beyond 0.99 of its range) and
    ``reward_feet_collision`` (always 0, as in the original).

    ## Starting State
    Every joint angle ``U(-0.1, 0.1)``, drawn in joint order; the torso's pose and all
    velocities from the simulator state saved after the first reset.

    ## Episode End
    Terminates when the torso is lower than 0.8 m or pitched by more than 1 rad (or when
    the observation is not finite, as in the original); truncated at 1000 steps.

    ## Info
    ``reset`` and ``step``: ``x_position``, ``z_position`` (torso, m), ``pitch`` (rad),
    ``distance_to_target`` (m); ``step`` adds the reward terms.

    ## Pixel Observation Space
    With ``obs_type="pixels"`` (``IfO/Hopper-pixels-v0``) the observation is what the GAIfO
    paper's visual agents see: the last ``frame_stack`` grayscale ``frame_size`` x
    ``frame_size`` images of a side camera, ``Box(0, 255, (4, 64, 64), uint8)`` by default,
    newest last; after ``reset`` every slot holds the first frame. The low-dimensional
    state is then in ``info["state"]`` (for debugging and scoring only).

    ## Arguments
    ``gym.make("IfO/Hopper-v0", **kwargs)`` passes these to the constructor:

    | Parameter       | Type          | Default   | Description                                             |
    |-----------------|---------------|-----------|---------------------------------------------------------|
    | `obs_type`      | str           | `"state"` | `"state"` or `"pixels"` (the registered ids set it)     |
    | `render_mode`   | str or None   | `None`    | `"rgb_array"`: `render()` returns an RGB image          |
    | `frame_size`    | int           | `64`      | side of a pixel observation's square frames             |
    | `frame_stack`   | int           | `4`       | frames per pixel observation                            |
    | `render_width`  | int           | `320`     | width of `render()`'s image                             |
    | `render_height` | int           | `240`     | height of `render()`'s image                            |

    ## Version History
    * v0: PyBullet's ``HopperBulletEnv-v0`` of ``pybullet-envs-gymnasium`` 0.6.0, step for step (tested
      in ``tests/test_differential.py``), on Gymnasium 1.x, with the pixel variant.
    """

    mjcf_file = "hopper.xml"
    state_dim = 15
    action_dim = 3
    power = 0.75
    foot_links = ("foot",)


class Walker2DEnv(WalkerEnv):
    """``IfO/Walker2D-v0``: make a two-legged robot walk forward.

    ## Description
    A planar two-legged robot (torso; thigh, leg and foot on each side) on a flat floor;
    the goal is to walk forward (+x) as fast as possible without falling. PyBullet's
    ``Walker2DBulletEnv``, as in the GAIfO paper; the module docstring lists the
    original's quirks kept.

    ## Action Space
    ``Box(-1, 1, (6,), float32)``; each entry is clipped to [-1, 1] and scaled to a torque
    (right leg first, then left; joints and bodies as named in ``walker2d.xml``):

    | Num | Action                  | Control Min | Control Max | Name (in XML)    | Joint | Type (Unit)         |
    |-----|-------------------------|-------------|-------------|------------------|-------|---------------------|
    | 0   | thigh joint torque      | -1          | 1           | thigh_joint      | hinge | torque (40 × a N·m) |
    | 1   | leg joint torque        | -1          | 1           | leg_joint        | hinge | torque (40 × a N·m) |
    | 2   | foot joint torque       | -1          | 1           | foot_joint       | hinge | torque (12 × a N·m) |
    | 3   | thigh left joint torque | -1          | 1           | thigh_left_joint | hinge | torque (40 × a N·m) |
    | 4   | leg left joint torque   | -1          | 1           | leg_left_joint   | hinge | torque (40 × a N·m) |
    | 5   | foot left joint torque  | -1          | 1           | foot_left_joint  | hinge | torque (12 × a N·m) |

    ## Observation Space
    ``Box(-5, 5, (22,), float32)``: 8 of the torso, 2 per joint, 1 per foot, clipped to ±5 (a
    joint angle is scaled to [-1, 1] between the joint's limits):

    | Num | Observation                             | Min | Max | Name (in XML)    | Joint | Type (Unit)               |
    |-----|-----------------------------------------|-----|-----|------------------|-------|---------------------------|
    | 0   | torso height above its start            | -5  | 5   | torso            | free  | position (m)              |
    | 1   | sin of the angle to the walk target     | -5  | 5   | torso            | free  | unitless                  |
    | 2   | cos of the angle to the walk target     | -5  | 5   | torso            | free  | unitless                  |
    | 3   | torso x velocity × 0.3 (yaw frame)      | -5  | 5   | torso            | free  | velocity (0.3 m/s)        |
    | 4   | torso y velocity × 0.3 (yaw frame)      | -5  | 5   | torso            | free  | velocity (0.3 m/s)        |
    | 5   | torso z velocity × 0.3                  | -5  | 5   | torso            | free  | velocity (0.3 m/s)        |
    | 6   | torso roll                              | -5  | 5   | torso            | free  | angle (rad)               |
    | 7   | torso pitch                             | -5  | 5   | torso            | free  | angle (rad)               |
    | 8   | thigh joint angle (scaled)              | -5  | 5   | thigh_joint      | hinge | unitless                  |
    | 9   | thigh joint speed × 0.1                 | -5  | 5   | thigh_joint      | hinge | ang. velocity (0.1 rad/s) |
    | 10  | leg joint angle (scaled)                | -5  | 5   | leg_joint        | hinge | unitless                  |
    | 11  | leg joint speed × 0.1                   | -5  | 5   | leg_joint        | hinge | ang. velocity (0.1 rad/s) |
    | 12  | foot joint angle (scaled)               | -5  | 5   | foot_joint       | hinge | unitless                  |
    | 13  | foot joint speed × 0.1                  | -5  | 5   | foot_joint       | hinge | ang. velocity (0.1 rad/s) |
    | 14  | thigh left joint angle (scaled)         | -5  | 5   | thigh_left_joint | hinge | unitless                  |
    | 15  | thigh left joint speed × 0.1            | -5  | 5   | thigh_left_joint | hinge | ang. velocity (0.1 rad/s) |
    | 16  | leg left joint angle (scaled)           | -5  | 5   | leg_left_joint   | hinge | unitless                  |
    | 17  | leg left joint speed × 0.1              | -5  | 5   | leg_left_joint   | hinge | ang. velocity (0.1 rad/s) |
    | 18  | foot left joint angle (scaled)          | -5  | 5   | foot_left_joint  | hinge | unitless                  |
    | 19  | foot left joint speed × 0.1             | -5  | 5   | foot_left_joint  | hinge | ang. velocity (0.1 rad/s) |
    | 20  | foot on the floor, one step before      | 0   | 1   | foot             | -     | 0 or 1                    |
    | 21  | foot left on the floor, one step before | 0   | 1   | foot_left        | -     | 0 or 1                    |

    ## Rewards
    The sum of five terms, each in ``info``: ``reward_alive`` (+1, or -1 once fallen),
    ``reward_progress`` (the change of the potential ``-distance_to_target / dt``, the walk
    target 1 km ahead on +x), ``reward_electricity`` (``-2 mean|a · joint speed| - 0.1
    mean a²``), ``reward_joints_at_limit`` (-0.1 per joint beyond 0.99 of its range) and
    ``reward_feet_collision`` (always 0, as in the original).

    ## Starting State
    Every joint angle ``U(-0.1, 0.1)``, drawn in joint order; the torso's pose and all
    velocities from the simulator state saved after the first reset.

    ## Episode End
    Terminates when the torso is lower than 0.8 m or pitched by more than 1 rad (or when
    the observation is not finite, as in the original); truncated at 1000 steps.

    ## Info
    ``reset`` and ``step``: ``x_position``, ``z_position`` (torso, m), ``pitch`` (rad),
    ``distance_to_target`` (m); ``step`` adds the reward terms.

    ## Pixel Observation Space
    With ``obs_type="pixels"`` (``IfO/Walker2D-pixels-v0``) the observation is what the GAIfO
    paper's visual agents see: the last ``frame_stack`` grayscale ``frame_size`` x
    ``frame_size`` images of a side camera, ``Box(0, 255, (4, 64, 64), uint8)`` by default,
    newest last; after ``reset`` every slot holds the first frame. The low-dimensional
    state is then in ``info["state"]`` (for debugging and scoring only).

    ## Arguments
    ``gym.make("IfO/Walker2D-v0", **kwargs)`` passes these to the constructor:

    | Parameter       | Type          | Default   | Description                                             |
    |-----------------|---------------|-----------|---------------------------------------------------------|
    | `obs_type`      | str           | `"state"` | `"state"` or `"pixels"` (the registered ids set it)     |
    | `render_mode`   | str or None   | `None`    | `"rgb_array"`: `render()` returns an RGB image          |
    | `frame_size`    | int           | `64`      | side of a pixel observation's square frames             |
    | `frame_stack`   | int           | `4`       | frames per pixel observation                            |
    | `render_width`  | int           | `320`     | width of `render()`'s image                             |
    | `render_height` | int           | `240`     | height of `render()`'s image                            |

    ## Version History
    * v0: PyBullet's ``Walker2DBulletEnv-v0`` of ``pybullet-envs-gymnasium`` 0.6.0, step for step (tested
      in ``tests/test_differential.py``), on Gymnasium 1.x, with the pixel variant.
    """

    mjcf_file = "walker2d.xml"
    state_dim = 22
    action_dim = 6
    power = 0.40
    foot_links = ("foot", "foot_left")
    joint_power = {"foot_joint": 30.0, "foot_left_joint": 30.0}
