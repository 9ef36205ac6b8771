"""Loading an MJCF robot from ``pybullet_data`` and indexing its joints and links."""

from __future__ import annotations

import os
from dataclasses import dataclass

import pybullet
import pybullet_data

#: Flags the reference environments load every MJCF robot with.
MJCF_FLAGS = (
    pybullet.URDF_USE_SELF_COLLISION
    | pybullet.URDF_USE_SELF_COLLISION_EXCLUDE_ALL_PARENTS
    | pybullet.URDF_GOOGLEY_UNDEFINED_COLORS
)


@dataclass(frozen=True)
class Joint:
    """An actuated joint: its index in the multibody and its position limits."""

    name: str
    index: int
    lower: float
    upper: float


@dataclass(frozen=True)
class MJCFRobot:
    """The multibodies of one MJCF file and the names of their joints and links.

    ``links`` maps each link name to ``(body_id, link_index)``; a body without joints
    (such as the pendulum rail) is listed under its base name with link index -1.
    ``joints`` lists, in file order, the actuated joints: MJCF joints whose names start
    with ``ignore`` (the planar root of the walkers) or ``jointfix`` (welds) are not.
    """

    bodies: tuple[int, ...]
    links: dict[str, tuple[int, int]]
    joints: dict[str, Joint]

    @property
    def main_body(self) -> int:
        """The body that carries the joints (the last one in the file)."""
        return self.bodies[-1]


def load_mjcf_robot(client, filename: str) -> MJCFRobot:
    """Load ``pybullet_data/mjcf/<filename>`` into ``client`` and index it.

    Every joint's default velocity motor is switched off (zero-force position control),
    as in the reference, so that only the torques we apply move the robot.
    """
    path = os.path.join(pybullet_data.getDataPath(), "mjcf", filename)
    bodies = tuple(client.loadMJCF(path, flags=MJCF_FLAGS))
    links: dict[str, tuple[int, int]] = {}
    joints: dict[str, Joint] = {}
    for body in bodies:
        n_joints = client.getNumJoints(body)
        if n_joints == 0:
            links[client.getBodyInfo(body)[0].decode()] = (body, -1)
        for j in range(n_joints):
            client.setJointMotorControl2(
                body, j, pybullet.POSITION_CONTROL, positionGain=0.1, velocityGain=0.1, force=0
            )
            info = client.getJointInfo(body, j)
            joint_name, link_name = info[1].decode(), info[12].decode()
            links[link_name] = (body, j)
            if not joint_name.startswith(("ignore", "jointfix")):
                joints[joint_name] = Joint(joint_name, j, float(info[8]), float(info[9]))
    return MJCFRobot(bodies=bodies, links=links, joints=joints)


def disable_motor(client, body: int, joint: int) -> None:
    """Turn a joint's motor off the way the reference does after a joint reset."""
    client.setJointMotorControl2(
        body,
        joint,
        controlMode=pybullet.POSITION_CONTROL,
        targetPosition=0,
        targetVelocity=0,
        positionGain=0.1,
        velocityGain=0.1,
        force=0,
    )
