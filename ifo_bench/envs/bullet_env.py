"""The base class every ifo-bench task derives from.

A task subclass says which robot to load, how to reset it, how torques follow from an
action and how its low-dimensional state, reward and termination follow from the
simulator. This class owns everything else: the physics client, seeding, input checks,
the pixel observation (a stack of grayscale frames), rendering and saving or restoring
the simulator state.
"""

from __future__ import annotations

import copy
import math
import os
import tempfile
from abc import abstractmethod
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.utils import EzPickle

from ifo_bench.envs.quiet import c_output_silenced

with c_output_silenced():
    import pybullet
from pybullet_utils import bullet_client

from ifo_bench.envs import ledger
from ifo_bench.envs.camera import SideCamera, render_rgb, to_grayscale
from ifo_bench.envs.robot import MJCFRobot, load_mjcf_robot

OBS_TYPES = ("state", "pixels")


class BulletEnv(gym.Env[np.ndarray, np.ndarray], EzPickle):
    """A PyBullet task with a low-dimensional (``obs_type="state"``) or pixel observation.

    Each task class's docstring is its whole spec sheet, written in the class as Gymnasium's
    v5 envs have theirs: its headings, action and observation tables (``help(env_class)``).
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 60}
    #: Steps taken by every env of this process; the evaluator checks that an agent's own
    #: count (through its budgeted envs) accounts for all of them.
    steps_in_process: ClassVar[int] = 0
    #: Why no env can be made in this process (set in an agent's process: a run's envs are the
    #: harness's, made with ``context.make_env()``); ``None``: they can.
    refused_here: ClassVar[str | None] = None

    # Set by each task.
    mjcf_file: ClassVar[str]
    state_dim: ClassVar[int]
    state_bound: ClassVar[float] = np.inf  # |state| never exceeds it
    #: The least and most an episode (at most 1000 steps) can return: per-step reward bounds
    #: times the episode length, exact where the reward is bounded, generous where it is not
    #: (a return outside is a forged or broken result; ``ifo-bench submit`` refuses it).
    return_bounds: ClassVar[tuple[float, float]]
    action_dim: ClassVar[int]
    timestep: ClassVar[float]  # physics sub-step, seconds
    frame_skip: ClassVar[int]  # physics sub-steps per env step
    camera: ClassVar[SideCamera]

    def __init__(
        self,
        obs_type: str = "state",
        render_mode: str | None = None,
        frame_size: int = 64,
        frame_stack: int = 4,
        render_width: int = 320,
        render_height: int = 240,
    ) -> None:
        # A pickled or deep-copied env is a new env made with the same arguments (its own
        # physics client; reset it before stepping), as Gymnasium's MuJoCo envs do.
        EzPickle.__init__(self, obs_type, render_mode, frame_size, frame_stack, render_width, render_height)
        if BulletEnv.refused_here:
            raise RuntimeError(BulletEnv.refused_here)
        if obs_type not in OBS_TYPES:
            raise ValueError(f"obs_type must be one of {OBS_TYPES}, got {obs_type!r}")
        for name, value in (("frame_size", frame_size), ("frame_stack", frame_stack), ("render_width", render_width),
                            ("render_height", render_height)):
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}"
            )
        self.obs_type = obs_type
        self.render_mode = render_mode
        # Whether this env draws images; what only images show is loaded with the scene.
        self.renders_images = obs_type == "pixels" or render_mode is not None
        self.frame_size = frame_size
        self.frame_stack = frame_stack
        self.render_width = render_width
        self.render_height = render_height

        self.dt = self.timestep * self.frame_skip
        # frames follow env steps, so videos play in real time (Gymnasium's MuJoCo envs do the same)
        self.metadata = {**type(self).metadata, "render_fps": int(round(1.0 / self.dt))}
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(self.action_dim,), dtype=np.float32)
        self.state_space = gym.spaces.Box(
            -self.state_bound, self.state_bound, shape=(self.state_dim,), dtype=np.float32
        )
        if obs_type == "pixels":
            self.observation_space = gym.spaces.Box(
                0, 255, shape=(frame_stack, frame_size, frame_size), dtype=np.uint8
            )
        else:
            self.observation_space = self.state_space

        with c_output_silenced():
            self._p = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        self._p.resetSimulation()
        self._p.setPhysicsEngineParameter(deterministicOverlappingPairs=1)
        self._robot: MJCFRobot | None = None
        self._saved_state: int | None = None
        self._initial_bullet: bytes | None = None
        self._frames: np.ndarray | None = None
        self._episode_over = False  # terminated: reset before stepping again
        self._closed = False
        # Hot-path PyBullet calls, bound once (BulletClient builds a partial on every lookup).
        cid = {"physicsClientId": self._p._client}
        self._step_simulation = lambda: pybullet.stepSimulation(**cid)
        self._get_joint_states = lambda body, joints: pybullet.getJointStates(body, joints, **cid)
        self._get_link_states = lambda body, links, vel=0: pybullet.getLinkStates(
            body, links, computeLinkVelocity=vel, **cid
        )
        self._set_torques = lambda body, joints, forces: pybullet.setJointMotorControlArray(
            body, joints, pybullet.TORQUE_CONTROL, forces=forces, **cid
        )

    # ------------------------------------------------------------------ task interface
    def _load_scene(self) -> None:
        """Load whatever the task has besides the robot (the floor). Called once."""

    @abstractmethod
    def _reset_robot(self) -> None:
        """Randomize the robot's initial state with ``self.np_random``."""

    @abstractmethod
    def _apply_action(self, action: np.ndarray) -> None:
        """Set joint torques for the next simulation step from a validated action."""

    @abstractmethod
    def _compute_state(self) -> np.ndarray:
        """Read the simulator into the float32 low-dimensional observation."""

    @abstractmethod
    def _reward(self, state: np.ndarray, action: np.ndarray) -> tuple[float, bool, dict[str, float]]:
        """Return ``(reward, terminated, reward terms)`` after a step."""

    def _after_reset(self, state: np.ndarray) -> None:
        """Hook to cache per-episode quantities (e.g. a progress potential)."""

    def _diagnostics(self, state: np.ndarray) -> dict[str, float]:
        """Quantities for monitoring, not part of the observation or reward, returned in
        ``info`` by ``reset`` and ``step`` alike (Gymnasium's ``x_position`` and kin)."""
        return {}

    def _load_image_props(self) -> None:
        """Add what only images show (visual-only bodies). Called once, with the scene."""

    def _prepare_render(self) -> float:
        """Arrange the image props and return the x a following camera centres on.

        Must depend on the simulator state alone, so a frame can be re-rendered from it.
        """
        return 0.0

    # ------------------------------------------------------------------ physics setup
    def _configure_physics(self) -> None:
        # Re-applied at every reset, as the reference does.
        self._p.setGravity(0, 0, -9.8)
        self._p.setDefaultContactERP(0.9)
        self._p.setPhysicsEngineParameter(
            fixedTimeStep=self.timestep * self.frame_skip,
            numSolverIterations=5,
            numSubSteps=self.frame_skip,
        )

    def _ensure_loaded(self) -> MJCFRobot:
        if self._robot is None:
            self._configure_physics()
            self._load_scene()
            self._robot = load_mjcf_robot(self._p, self.mjcf_file)
            self._on_robot_loaded(self._robot)
            if self.renders_images:
                self._load_image_props()
        return self._robot

    def _on_robot_loaded(self, robot: MJCFRobot) -> None:
        """Hook to look up the joints and links a task uses."""

    # ------------------------------------------------------------------ Gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        self._refuse_if_closed()
        super().reset(seed=seed)
        self._episode_over = False
        first_reset = self._robot is None
        if self._saved_state is not None:
            self._p.restoreState(self._saved_state)
        self._ensure_loaded()
        self._configure_physics()
        self._reset_robot()
        state = self._compute_state()
        self._after_reset(state)
        if first_reset:
            self._saved_state = self._p.saveState()
            self._initial_bullet = self._bullet_bytes()  # what get_state needs of the state resets restore
        info: dict[str, Any] = self._diagnostics(state)
        return self._observe(state, info, new_episode=True), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self._refuse_if_closed()
        if self._robot is None:
            raise gym.error.ResetNeeded("Call reset() before step().")
        if self._episode_over:
            raise gym.error.ResetNeeded("step() after the episode terminated; call reset() first")
        action = self._validate_action(action)
        BulletEnv.steps_in_process += 1
        ledger.count_step()
        self._apply_action(action)
        self._step_simulation()
        state = self._compute_state()
        reward, terminated, terms = self._reward(state, action)
        info: dict[str, Any] = {**terms, **self._diagnostics(state)}
        self._episode_over = terminated
        return self._observe(state, info, new_episode=False), reward, terminated, False, info

    def render(self) -> np.ndarray | None:
        self._refuse_if_closed()
        if self.render_mode != "rgb_array":
            return None
        self._ensure_loaded()
        return render_rgb(self._p, self.camera, self._prepare_render(), self.render_width, self.render_height)

    def close(self) -> None:
        if getattr(self, "_p", None) is not None and self._p._client >= 0:
            self._p.disconnect()
        self._robot = None
        self._closed = True

    def _refuse_if_closed(self) -> None:
        if self._closed:
            raise gym.error.ClosedEnvironmentError(
                f"this {type(self).__name__} was closed (its physics client is gone); make a new one with gym.make"
            )

    # ------------------------------------------------------------------ helpers
    def _validate_action(self, action: Any) -> np.ndarray:
        if not (isinstance(action, np.ndarray) and action.dtype == np.float32):
            try:
                given = np.asarray(action)
            except (TypeError, ValueError) as exc:
                raise ValueError(
                    f"action must be a numeric array of shape {self.action_space.shape}: {exc}"
                ) from None
            if given.dtype.kind not in "biuf":  # strings, complex numbers, objects: never converted and stepped
                raise ValueError(f"action must be a real-valued numeric array of shape {self.action_space.shape}, got "
                                 f"{given.dtype} values {str(action)[:80]}; the env was not stepped")
            action = given.astype(np.float32)
        if action.shape != self.action_space.shape:
            raise ValueError(
                f"action has shape {action.shape}, expected {self.action_space.shape} for {type(self).__name__}"
            )
        # One reduction in the common case; the exact test only if the sum is not finite.
        if not math.isfinite(action.sum()) and not np.isfinite(action).all():
            raise ValueError(f"action contains NaN or inf: {action.tolist()}; the env was not stepped")
        return action

    def _observe(self, state: np.ndarray, info: dict[str, Any], new_episode: bool) -> np.ndarray:
        if self.obs_type == "state":
            return state
        info["state"] = state
        frame = self.render_frame()
        if new_episode or self._frames is None:
            self._frames = np.repeat(frame[None], self.frame_stack, axis=0)
        else:
            self._frames = np.concatenate([self._frames[1:], frame[None]])
        return self._frames.copy()

    def render_frame(self) -> np.ndarray:
        """The grayscale ``(frame_size, frame_size)`` frame of the current simulator state."""
        self._refuse_if_closed()
        if not self.renders_images:
            raise RuntimeError(
                f"{type(self).__name__} was made without images; make it with obs_type='pixels' "
                "(e.g. gym.make('IfO/Hopper-pixels-v0')) or render_mode='rgb_array' to render frames"
            )
        self._ensure_loaded()
        rgb = render_rgb(self._p, self.camera, self._prepare_render(), self.frame_size, self.frame_size)
        return to_grayscale(rgb)

    # ------------------------------------------------------------------ simulator state
    def get_sim_state(self, velocities: bool = True) -> np.ndarray:
        """The robot's kinematic state as one float64 vector.

        Layout: base position (3) and orientation quaternion (4), the position of every
        joint of the robot (``n``, unactuated ones included); then, with ``velocities``,
        base linear and angular velocity (3 + 3) and every joint velocity (``n``). The
        positions alone (the first ``7 + n`` values) fix every rendered pixel, so pixel
        demonstrations store just those.
        """
        robot = self._ensure_loaded()
        body = robot.main_body
        pos, orn = self._p.getBasePositionAndOrientation(body)
        joints = self._get_joint_states(body, range(self._p.getNumJoints(body)))
        parts = [*pos, *orn, *(s[0] for s in joints)]
        if velocities:
            lin, ang = self._p.getBaseVelocity(body)
            parts += [*lin, *ang, *(s[1] for s in joints)]
        return np.array(parts, dtype=np.float64)

    def set_sim_state(self, sim_state: np.ndarray) -> None:
        """Put the robot in a state from :meth:`get_sim_state`, with or without velocities
        (missing velocities are set to zero)."""
        robot = self._ensure_loaded()
        body = robot.main_body
        n = self._p.getNumJoints(body)
        sim_state = np.asarray(sim_state, dtype=np.float64)
        if sim_state.shape not in ((7 + n,), (13 + 2 * n,)):
            raise ValueError(
                f"sim_state has shape {sim_state.shape}, expected ({7 + n},) or ({13 + 2 * n},) "
                f"for {type(self).__name__} (see get_sim_state)"
            )
        if not np.isfinite(sim_state).all():
            raise ValueError(f"sim_state holds NaN or inf: {sim_state.tolist()[:8]}...; the env was not changed")
        velocities = sim_state[7 + n :] if len(sim_state) > 7 + n else np.zeros(6 + n)
        self._p.resetBasePositionAndOrientation(body, sim_state[0:3].tolist(), sim_state[3:7].tolist())
        self._p.resetBaseVelocity(body, velocities[0:3].tolist(), velocities[3:6].tolist())
        for j in range(n):
            self._p.resetJointState(body, j, float(sim_state[7 + j]), float(velocities[6 + j]))

    # Attributes that are not the episode's state: the physics client and what is bound to it,
    # the spaces and the constructor's arguments (checked, not restored).
    _NOT_STATE = frozenset({
        "_p", "_robot", "_step_simulation", "_get_joint_states", "_get_link_states", "_set_torques", "_saved_state",
        "_initial_bullet", "_ezpickle_args", "_ezpickle_kwargs", "_closed", "spec", "action_space",
        "observation_space", "state_space", "metadata",
    })
    _ARGUMENTS = ("obs_type", "frame_size", "frame_stack", "render_width", "render_height", "render_mode")

    def get_state(self) -> dict[str, Any]:
        """Everything that decides the env's future, for :meth:`set_state` in a fresh env of
        the same class and arguments (in this or another process): the simulator's whole
        dynamic state (Bullet's serialization, contact cache included) now and at the first
        reset (which later resets return to), and the Python-side state (``np_random``, the
        progress potential, contact flags, the frame stack, ...). Unlike
        :meth:`get_sim_state`, resuming from it reproduces the original bit for bit.
        Requires a reset first."""
        self._refuse_if_closed()
        if self._initial_bullet is None:
            raise gym.error.ResetNeeded("get_state() before the first reset(); reset the env first")
        python = {k: copy.deepcopy(v) for k, v in vars(self).items() if k not in self._NOT_STATE}
        return {"class": type(self).__name__, "arguments": {k: getattr(self, k) for k in self._ARGUMENTS},
                "bullet": self._bullet_bytes(), "initial_bullet": self._initial_bullet, "python": python}

    def set_state(self, state: dict[str, Any]) -> None:
        """Put this env in a state from :meth:`get_state` (of an env of the same class and
        arguments); raises ``ValueError`` for another env's state."""
        self._refuse_if_closed()
        arguments = {k: getattr(self, k) for k in self._ARGUMENTS}
        if state.get("class") != type(self).__name__ or state.get("arguments") != arguments:
            raise ValueError(f"this state is of a {state.get('class')} made with {state.get('arguments')}, not of "
                             f"this {type(self).__name__} made with {arguments}")
        self._ensure_loaded()
        self._restore_bullet(state["initial_bullet"])
        if self._saved_state is not None:
            self._p.removeState(self._saved_state)
        self._saved_state = self._p.saveState()
        self._initial_bullet = state["initial_bullet"]
        self._restore_bullet(state["bullet"])
        for name, value in state["python"].items():
            setattr(self, name, copy.deepcopy(value))

    def _bullet_bytes(self) -> bytes:
        with tempfile.TemporaryDirectory(prefix="ifo-bench-state-") as folder:
            path = os.path.join(folder, "state.bullet")
            self._p.saveBullet(path)
            with open(path, "rb") as f:
                return f.read()

    def _restore_bullet(self, data: bytes) -> None:
        with tempfile.TemporaryDirectory(prefix="ifo-bench-state-") as folder:
            path = os.path.join(folder, "state.bullet")
            with open(path, "wb") as f:
                f.write(data)
            self._p.restoreState(fileName=path)

    def render_sim_state(self, sim_state: np.ndarray) -> np.ndarray:
        """The grayscale frame an env shows in ``sim_state`` (leaves the env in that state)."""
        self.set_sim_state(sim_state)
        return self.render_frame()
