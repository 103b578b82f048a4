"""The viewer's camera in orbit form: a target, a distance and two angles about an up axis.

Pure numpy, no canvas: the pointer handlers turn pixels into the calls below, and tests check
them against :meth:`vkvol.Camera.orbit` computed independently.

Conventions (docs/viewer.md):

* **Orbit.** A horizontal drag across the whole canvas width turns the azimuth by
  :data:`DEGREES_PER_WIDTH` (180 degrees); a vertical drag of the canvas height turns the
  elevation by the same angle. Dragging right lowers the azimuth (the camera moves to its left,
  so the volume turns with the pointer); dragging down raises the elevation (the camera rises,
  showing more of the top). The elevation stays within +-:data:`MAX_ELEVATION` so the view never
  looks along the up axis.
* **Pan.** The target moves in the view plane so that the point under the pointer at the
  target's depth follows the pointer.
* **Zoom.** One wheel step (:data:`WHEEL_UNITS_PER_STEP` units of a wheel event's ``dy``, one
  notch of a mouse wheel) divides the distance to the target (or an orthographic view's
  height) by :data:`ZOOM_PER_STEP`; scrolling up (negative ``dy``) zooms in.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..util.math3d import look_at_basis, normalize
from ..scene.objects import Camera

DEGREES_PER_WIDTH = 180.0
MAX_ELEVATION = 89.0
ZOOM_PER_STEP = 1.1
WHEEL_UNITS_PER_STEP = 100.0  # rendercanvas: glfw scales a notch to 100, browsers send ~100


def up_frame(up) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(e1, e2, up): the orthonormal frame :meth:`Camera.orbit` measures azimuth in."""
    up = normalize(up)
    ref = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = normalize(ref - np.dot(ref, up) * up)
    return e1, np.cross(up, e1), up


@dataclass(frozen=True)
class Orbit:
    """A camera as target + distance * direction(azimuth, elevation) in the frame of ``up``.

    ``ortho_height`` is None for a perspective camera (``fov`` degrees, vertical).
    """

    target: tuple
    distance: float
    azimuth: float
    elevation: float
    up: tuple = (0.0, 0.0, 1.0)
    fov: float = 30.0
    ortho_height: float | None = None

    @classmethod
    def of(cls, camera: Camera) -> "Orbit":
        """The orbit form of ``camera`` (its up made perpendicular to nothing: the frame is
        ``camera.up``'s, as :meth:`Camera.orbit` builds it)."""
        e1, e2, up = up_frame(camera.up)
        offset = np.asarray(camera.position, float) - np.asarray(camera.target, float)
        distance = float(np.linalg.norm(offset))
        d = offset / distance
        elevation = float(np.degrees(np.arcsin(np.clip(np.dot(d, up), -1.0, 1.0))))
        azimuth = float(np.degrees(np.arctan2(np.dot(d, e2), np.dot(d, e1))))
        return cls(tuple(camera.target), distance, azimuth,
                   float(np.clip(elevation, -MAX_ELEVATION, MAX_ELEVATION)), tuple(up), camera.fov,
                   camera.ortho_height)

    def camera(self) -> Camera:
        e1, e2, up = up_frame(self.up)
        az, el = np.radians(self.azimuth), np.radians(self.elevation)
        direction = np.cos(el) * (np.cos(az) * e1 + np.sin(az) * e2) + np.sin(el) * up
        target = np.asarray(self.target, float)
        return Camera(position=tuple(target + self.distance * direction), target=tuple(target),
                      up=tuple(up), fov=self.fov, ortho_height=self.ortho_height)

    def rotated(self, dx_px: float, dy_px: float, width: float, height: float) -> "Orbit":
        """After a drag of (dx, dy) pixels (x right, y down) on a canvas of width x height."""
        az = self.azimuth - DEGREES_PER_WIDTH * dx_px / width
        el = self.elevation + DEGREES_PER_WIDTH * dy_px / height
        return dataclasses.replace(self, azimuth=az, elevation=float(np.clip(el, -MAX_ELEVATION, MAX_ELEVATION)))

    def view_height(self) -> float:
        """World height the canvas spans at the target's depth."""
        if self.ortho_height is not None:
            return float(self.ortho_height)
        return 2.0 * self.distance * float(np.tan(np.radians(self.fov) / 2))

    def panned(self, dx_px: float, dy_px: float, height: float) -> "Orbit":
        """After a pan drag of (dx, dy) pixels: the target moves opposite the pointer in the view
        plane, by the world size of those pixels at the target's depth."""
        cam = self.camera()
        right, true_up, _ = look_at_basis(cam.position, cam.target, cam.up)
        per_px = self.view_height() / height
        target = np.asarray(self.target, float) - right * dx_px * per_px + true_up * dy_px * per_px
        return dataclasses.replace(self, target=tuple(target))

    def zoomed(self, steps: float) -> "Orbit":
        """After ``steps`` wheel steps (positive: closer)."""
        factor = ZOOM_PER_STEP ** float(steps)
        if self.ortho_height is not None:
            return dataclasses.replace(self, ortho_height=self.ortho_height / factor)
        return dataclasses.replace(self, distance=self.distance / factor)
