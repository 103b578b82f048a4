"""vkvol: volume ray casting with Vulkan compute shaders, on any Vulkan device (lavapipe too).

Importing vkvol does not load libvulkan; the GPU code loads when a :class:`Renderer` is made.

>>> import vkvol
>>> vol = vkvol.phantom("sphere", 64)
>>> with vkvol.Renderer() as r:                                   # doctest: +SKIP
...     result = r.render(vol, size=(256, 256))
>>> vkvol.save("sphere.png", result)                               # doctest: +SKIP
"""

from __future__ import annotations

from .version import __version__
from .errors import DeviceError, VkvolError
from .sources.phantoms import phantom
from .classify.channels import Channel
from .classify.classification import Classification
from .classify.labels import Label, LabelTable
from .rendering.renderer import Renderer
from .rendering.result import RenderResult, save
from .scene.objects import Camera, Iso, Light, Plane, Shading
from .scene.volumes import Scene, SceneVolume
from .scene.framing import default_camera
from .scene.settings import Environment, RenderSettings
from .classify.transfer import TransferFunction
from .sources.formats import load as load_file
from .sources.volume import Volume
from . import compat

compat.install()  # the 0.1 module paths (vkvol.renderer, vkvol.layout, ...) for one release


def load(path, **kwargs) -> Volume:
    """Read a volume file (see :mod:`vkvol.sources.formats`)."""
    return load_file(path, **kwargs)


def render(volume, **kwargs) -> RenderResult:
    """One-call convenience: open a renderer, render, close it."""
    with Renderer() as r:
        return r.render(volume, **kwargs)


def __getattr__(name):
    # The viewer needs rendercanvas (the ``view`` extra): imported only when asked for.
    if name == "Viewer":
        from .viewer import Viewer  # rendercanvas: the "view" extra
        return Viewer
    old = compat.old_module(name)  # a 0.1 module path: vkvol.diagnostics.blank_reasons(...)
    if old is not None:
        return old
    raise AttributeError(f"module 'vkvol' has no attribute {name!r}")


__all__ = ["Camera", "Channel", "Classification", "DeviceError", "Environment", "Iso", "Label", "LabelTable", "Light", "Plane", "Renderer", "RenderResult", "RenderSettings", "Scene", "SceneVolume", "Shading",
           "TransferFunction", "Volume", "VkvolError", "Viewer", "default_camera", "load", "phantom", "render", "save",
           "__version__"]
