"""Side cameras and the renderer that turns a simulator state into pixels.

Every image is rendered with PyBullet's software (TinyRenderer) rasterizer, so it depends
only on the simulator state and the camera, never on a GPU or a window.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet

# Fixed light, so that images do not depend on any renderer default that might change.
_LIGHT_DIRECTION = (0.4, -1.0, 1.0)


@dataclass(frozen=True)
class SideCamera:
    """A camera looking at the x-z plane from the -y side, where every task moves.

    ``target`` is the point looked at; with ``follow_x`` its x is replaced by the x of the
    tracked body, so the camera travels with a walker while height stays fixed (a fall is
    visible as the body leaving the frame's centre line, progress as the floor scrolling).
    """

    target: tuple[float, float, float]
    distance: float
    pitch: float = -5.0
    fov: float = 60.0
    follow_x: bool = False

    def matrices(self, tracked_x: float, width: int, height: int) -> tuple[list, list]:
        x, y, z = self.target
        if self.follow_x:
            x = tracked_x
        view = pybullet.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=(x, y, z),
            distance=self.distance,
            yaw=0.0,
            pitch=self.pitch,
            roll=0.0,
            upAxisIndex=2,
        )
        projection = pybullet.computeProjectionMatrixFOV(
            fov=self.fov, aspect=width / height, nearVal=0.1, farVal=100.0
        )
        return view, projection


def render_rgb(client, camera: SideCamera, tracked_x: float, width: int, height: int) -> np.ndarray:
    """Render an ``(height, width, 3)`` uint8 RGB image of the current simulator state."""
    view, projection = camera.matrices(tracked_x, width, height)
    _, _, rgba, _, _ = client.getCameraImage(
        width,
        height,
        viewMatrix=view,
        projectionMatrix=projection,
        renderer=pybullet.ER_TINY_RENDERER,
        flags=pybullet.ER_NO_SEGMENTATION_MASK,
        shadow=0,
        lightDirection=_LIGHT_DIRECTION,
    )
    return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3]


def to_grayscale(rgb: np.ndarray) -> np.ndarray:
    """ITU-R 601 luma in integer arithmetic, so the result is exact on every platform."""
    weighted = rgb.astype(np.uint32) @ np.array([299, 587, 114], dtype=np.uint32)
    return ((weighted + 500) // 1000).astype(np.uint8)
