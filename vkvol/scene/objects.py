"""Scene description: camera, lights, shading and iso surfaces (plain dataclasses, no GPU)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import VkvolError
from ..util.math3d import look_at_basis, normalize


def _vec3(name: str, value) -> tuple[float, float, float]:
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise VkvolError(f"{name} must be three numbers, got {value!r}") from None
    if arr.size != 3 or not np.all(np.isfinite(arr)):
        raise VkvolError(f"{name} must be three finite numbers, got {value!r}")
    return tuple(float(v) for v in arr)


@dataclass
class Camera:
    """A pinhole (perspective) or orthographic camera in world space.

    Parameters
    ----------
    position, target, up : 3 floats
        Eye position, the point looked at, and the approximate up direction.
    fov : float
        Vertical field of view in degrees (perspective).
    ortho_height : float or None
        World height of the view for an orthographic camera; None for perspective.
    """

    position: tuple = (0.0, 0.0, 10.0)
    target: tuple = (0.0, 0.0, 0.0)
    up: tuple = (0.0, 0.0, 1.0)
    fov: float = 30.0
    ortho_height: float | None = None

    def __post_init__(self):
        self.position = _vec3("camera position", self.position)
        self.target = _vec3("camera target", self.target)
        self.up = _vec3("camera up", self.up)
        if not (0.0 < float(self.fov) < 180.0):
            raise VkvolError(f"field of view must be between 0 and 180 degrees, got {self.fov}")
        if self.ortho_height is not None and not float(self.ortho_height) > 0:
            raise VkvolError(f"orthographic height must be positive, got {self.ortho_height}")
        if np.allclose(self.position, self.target):
            raise VkvolError("camera position and target are the same point")
        try:
            look_at_basis(self.position, self.target, self.up)
        except ValueError:
            raise VkvolError("camera up vector is parallel to the viewing direction; "
                             "choose another --up") from None

    @property
    def orthographic(self) -> bool:
        return self.ortho_height is not None

    @classmethod
    def orbit(cls, center, radius: float, azimuth: float = 60.0, elevation: float = 20.0,
              zoom: float = 1.0, fov: float = 30.0, up=(0.0, 0.0, 1.0),
              ortho: bool = False) -> "Camera":
        """A camera on a sphere around ``center`` that frames a ball of ``radius``.

        Azimuth is measured in the plane normal to ``up`` (for up = +z: from +x toward +y),
        elevation toward ``up``; ``zoom`` > 1 moves closer.
        """
        if not zoom > 0:
            raise VkvolError(f"zoom must be positive, got {zoom}")
        up = normalize(up)
        # An orthonormal frame (e1, e2, up) so that up = +z gives the usual x/y azimuth.
        ref = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = normalize(ref - np.dot(ref, up) * up)
        e2 = np.cross(up, e1)
        az, el = np.radians(azimuth), np.radians(elevation)
        direction = np.cos(el) * (np.cos(az) * e1 + np.sin(az) * e2) + np.sin(el) * up
        distance = radius / np.sin(np.radians(fov) / 2) / zoom
        center = np.asarray(center, float)
        ortho_height = 2.0 * radius / zoom if ortho else None
        return cls(position=tuple(center + distance * direction), target=tuple(center), up=tuple(up),
                   fov=fov, ortho_height=ortho_height)

    def rays_basis(self, aspect: float):
        """(eye, right, up, forward): right/up scaled so pixel ndc (x, y) in [-1, 1] maps to
        ``forward + x right + y up`` (perspective) or an offset of ``x right + y up`` (ortho)."""
        right, up, forward = look_at_basis(self.position, self.target, self.up)
        if self.orthographic:
            half_h = 0.5 * float(self.ortho_height)
        else:
            half_h = np.tan(np.radians(self.fov) / 2)
        return np.asarray(self.position), right * half_h * aspect, up * half_h, forward

    def camera_to_world(self, v) -> np.ndarray:
        """A camera-space direction (x right, y up, z toward the viewer) in world space."""
        right, up, forward = look_at_basis(self.position, self.target, self.up)
        v = np.asarray(v, float)
        return v[0] * right + v[1] * up - v[2] * forward


LIGHT_KINDS = ("headlight", "directional", "point")


@dataclass
class Light:
    """A light for Blinn/Phong shading.

    ``vector`` is, for a directional light, the direction *toward* the light (the ``l`` of the
    shading formula), in world or camera space; for a point light, its position (world or camera
    space, relative to the eye). A headlight is a directional light at the camera, (0, 0, 1) in
    camera space. ``attenuation`` (c, l, q) divides a point light by ``c + l d + q d^2``.
    """

    kind: str = "headlight"
    vector: tuple = (0.0, 0.0, 1.0)
    intensity: float = 1.0
    color: tuple = (1.0, 1.0, 1.0)
    space: str = "world"
    attenuation: tuple = (1.0, 0.0, 0.0)

    def __post_init__(self):
        if self.kind not in LIGHT_KINDS:
            raise VkvolError(f"unknown light kind {self.kind!r}; use one of {', '.join(LIGHT_KINDS)}")
        if self.kind == "headlight":
            self.vector, self.space = (0.0, 0.0, 1.0), "camera"
        self.vector = _vec3("light vector", self.vector)
        self.color = _vec3("light colour", self.color)
        self.attenuation = _vec3("light attenuation", self.attenuation)
        if self.space not in ("world", "camera"):
            raise VkvolError(f"light space must be world or camera, got {self.space!r}")
        if not np.isfinite(self.intensity) or self.intensity < 0:
            raise VkvolError(f"light intensity must be a non-negative number, got {self.intensity}")
        if self.kind == "directional" and np.linalg.norm(self.vector) == 0:
            raise VkvolError("a directional light needs a non-zero direction")
        if self.kind == "point" and self.attenuation[0] <= 0 and not any(self.attenuation[1:]):
            raise VkvolError("point-light attenuation must be positive")

    @classmethod
    def headlight(cls, intensity: float = 1.0) -> "Light":
        return cls("headlight", intensity=intensity)

    @classmethod
    def fill(cls, intensity: float = 0.3) -> "Light":
        """The recommended fill light: dim, from the upper left, slightly in front (camera space)."""
        return cls("directional", vector=tuple(normalize([-1.0, 0.6, 0.4])), intensity=intensity,
                   space="camera")

    @classmethod
    def parse(cls, text: str) -> "Light":
        """Parse the CLI syntax ``headlight[:I]``, ``directional:dx,dy,dz[:I]``,
        ``point:x,y,z[:I]``, each optionally followed by ``:r,g,b`` (colour), ``:camera`` or
        ``:world`` (space) and, for point lights, ``:att=c,l,q``."""
        parts = [p.strip() for p in str(text).split(":")]
        kind = parts[0].lower()
        if kind not in LIGHT_KINDS:
            raise VkvolError(f"--light {text!r}: kind must be headlight, directional or point")
        rest = parts[1:]
        kwargs = {}
        try:
            if kind != "headlight":
                if not rest:
                    raise ValueError("missing direction/position x,y,z")
                kwargs["vector"] = tuple(float(x) for x in rest.pop(0).split(","))
            for p in rest:
                if p in ("camera", "world"):
                    kwargs["space"] = p
                elif p.startswith("att="):
                    kwargs["attenuation"] = tuple(float(x) for x in p[4:].split(","))
                elif "," in p:
                    kwargs["color"] = tuple(float(x) for x in p.split(","))
                else:
                    kwargs["intensity"] = float(p)
        except ValueError as exc:
            raise VkvolError(f"--light {text!r}: {exc}") from None
        return cls(kind, **kwargs)

    def world_vector(self, camera: Camera) -> tuple[np.ndarray, bool]:
        """(vector in world space, is_point)."""
        if self.space == "camera":
            if self.kind == "point":
                return np.asarray(camera.position) + camera.camera_to_world(self.vector), True
            return normalize(camera.camera_to_world(self.vector)), False
        if self.kind == "point":
            return np.asarray(self.vector, float), True
        return normalize(self.vector), False


SPECULAR_MODELS = ("blinn", "phong")


@dataclass
class Shading:
    """Blinn/Phong material and lighting switches.

    ``gradient_threshold`` gates shading: where ``|grad u|`` (u: the windowed value, per voxel of
    the smallest spacing) is below it, a sample keeps its unlit transfer-function colour.
    """

    ka: float = 0.1
    kd: float = 0.7
    ks: float = 0.2
    shininess: float = 32.0
    specular: str = "blinn"
    specular_color: tuple = (1.0, 1.0, 1.0)
    ambient_color: tuple = (1.0, 1.0, 1.0)
    two_sided: bool = True
    gradient_threshold: float = 1e-3
    gradient_step: float = 1.0

    def __post_init__(self):
        for name in ("ka", "kd", "ks"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v < 0:
                raise VkvolError(f"--{name} must be a non-negative number, got {v}")
        if not float(self.shininess) > 0:
            raise VkvolError(f"--shininess must be positive, got {self.shininess}")
        if self.specular not in SPECULAR_MODELS:
            raise VkvolError(f"--specular must be blinn or phong, got {self.specular!r}")
        if not float(self.gradient_step) > 0:
            raise VkvolError(f"gradient step must be positive, got {self.gradient_step}")
        if not float(self.gradient_threshold) >= 0:
            raise VkvolError(f"gradient threshold must be >= 0, got {self.gradient_threshold}")
        self.specular_color = _vec3("specular colour", self.specular_color)
        self.ambient_color = _vec3("ambient colour", self.ambient_color)


@dataclass
class Iso:
    """One isosurface: a value in data units, an optional straight RGB colour and an opacity."""

    value: float
    color: tuple | None = None
    opacity: float = 1.0

    @classmethod
    def parse_list(cls, text: str) -> list["Iso"]:
        """``0.4`` or ``0.4,0.6`` or ``0.4:r,g,b[,a];0.6`` (``;`` separates coloured values)."""
        out = []
        chunks = [c for c in str(text).split(";") if c.strip()]
        if len(chunks) == 1 and ":" not in chunks[0]:
            chunks = chunks[0].split(",")
        try:
            for chunk in chunks:
                value, _, col = chunk.partition(":")
                iso = cls(float(value))
                if col:
                    c = [float(x) for x in col.split(",")]
                    if len(c) not in (3, 4):
                        raise ValueError("colour must be r,g,b or r,g,b,a")
                    iso.color = tuple(c[:3])
                    if len(c) == 4:
                        iso.opacity = c[3]
                out.append(iso)
        except ValueError as exc:
            raise VkvolError(f"--iso {text!r}: {exc}") from None
        if not out:
            raise VkvolError("--iso needs at least one value")
        for iso in out:
            if not np.isfinite(iso.value) or not (0 <= iso.opacity <= 1):
                raise VkvolError(f"--iso {text!r}: values must be finite, opacity in [0, 1]")
        return out


@dataclass(frozen=True, init=False)
class Plane:
    """A clipping plane in world space: the points p with ``dot(normal, p) + d >= 0`` are kept
    (the side the normal points to).

    ``Plane(normal, d)`` or ``Plane(normal=..., point=...)`` (a point on the plane); the normal
    need not be a unit vector (the kept side does not depend on its length).
    """

    normal: tuple
    d: float

    def __init__(self, normal, d: float | None = None, *, point=None):
        n = _vec3("clipping plane normal", normal)
        if not any(n):
            raise VkvolError("clipping plane normal must not be zero")
        if point is not None and d is not None:
            raise VkvolError("give a clipping plane either d or a point, not both")
        if point is not None:
            d = -float(np.dot(n, _vec3("clipping plane point", point)))
        try:
            d = float(0.0 if d is None else d)
        except (TypeError, ValueError):
            raise VkvolError(f"clipping plane d must be a number, got {d!r}") from None
        if not np.isfinite(d):
            raise VkvolError(f"clipping plane d must be finite, got {d}")
        object.__setattr__(self, "normal", n)
        object.__setattr__(self, "d", d)

    @classmethod
    def parse(cls, text: str) -> "Plane":
        """``nx,ny,nz,d`` (the CLI's --clip and the scene key ``clip``)."""
        try:
            v = [float(x) for x in str(text).split(",")]
        except ValueError:
            v = []
        if len(v) != 4:
            raise VkvolError(f"clipping plane must be nx,ny,nz,d (four numbers), got {text!r}")
        return cls(v[:3], v[3])

    def text(self) -> str:
        """The ``nx,ny,nz,d`` form :meth:`parse` reads."""
        return ",".join(f"{x!r}" for x in (*self.normal, self.d))


def parse_crop(text: str) -> tuple:
    """``x0:x1,y0:y1,z0:z1`` as ((x0, x1), (y0, y1), (z0, z1)) floats, each lo < hi."""
    parts = str(text).split(",")
    try:
        box = tuple(tuple(float(v) for v in p.split(":")) for p in parts)
    except ValueError:
        box = ()
    if len(box) != 3 or any(len(r) != 2 for r in box):
        raise VkvolError(f"crop box must be x0:x1,y0:y1,z0:z1, got {text!r}")
    return box
