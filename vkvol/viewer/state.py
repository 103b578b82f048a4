"""What a viewer shows, held as ``vkvol render`` holds it: the parsed render flags.

The viewer keeps the same namespace the CLI parses (every scene key of :mod:`vkvol.config.schema`),
builds its :class:`~vkvol.scene.settings.RenderSettings` and camera with the CLI's own code
(:mod:`vkvol.config.arguments`), and changes it key by key when the user switches a mode. So the
scene text it writes is exactly what ``vkvol render --scene`` reads back, and a refined frame is
the frame ``vkvol render`` makes of that scene.
"""

from __future__ import annotations

import copy

from ..config import arguments, schema
from ..config.parser import build_parser, parse
from ..errors import VkvolError
from ..contract.modes import GRADIENTS, RENDER_MODES
from ..classify.presets import PRESETS
from ..scene.objects import Camera
from ..config.scenefile import to_json, to_toml
from ..sources.volume import Volume

#: The camera keys a viewer writes (its camera is explicit once the user has turned it).
CAMERA_KEYS = ("azimuth", "elevation", "zoom", "camera_pos", "camera_target", "up", "fov", "ortho")

#: Light set-ups the ``l`` key steps through: keys of the scene each one sets.
LIGHTINGS = (
    ("headlight", {"light": ["headlight"], "fill": False, "lights": None}),
    ("headlight + fill", {"light": ["headlight"], "fill": True, "lights": None}),
    ("no lights", {"light": None, "fill": False, "lights": "none"}),
)
#: Environments the ``e`` key steps through (None: none).
ENVIRONMENTS = (None, "sky", "studio", "white")
#: Shadow methods the ``h`` key steps through: cheap to exact.
SHADOW_CYCLE = ("none", "volume", "rays")
#: Keys that only shaded (compositing) modes take, with the value a projection or the path
#: tracer gets instead; the scene's own values are kept aside and come back with dvr or iso.
SHADED_KEYS = {"shadows": "none", "ao": False, "scattering_blend": None, "phase": None}


def default_args():
    """The render flags' namespace with every default, as ``vkvol render`` parses no flags."""
    return parse(build_parser(), ["render"])


def apply_options(args, options: dict) -> None:
    """Set scene keys on ``args`` from Python values (the values a scene file holds: numbers,
    strings, lists; tuples are taken as lists); VkvolError names a bad key or value."""
    fields = schema.scene_fields()
    for key, value in options.items():
        field = fields.get(key)
        if field is None:
            raise VkvolError(f"unknown viewer option {key!r}; options are the scene keys of vkvol render "
                             "(its flags' long names with _ for -, e.g. camera_pos)")
        if value is None:
            setattr(args, key, None)
            continue
        if isinstance(value, tuple):
            value = list(value)
        try:
            setattr(args, key, field.from_value(value))
        except schema.FieldError as exc:
            raise VkvolError(f"viewer option {key!r} {exc}") from None


class ViewState:
    """The scene of a viewer: flags namespace, volume, settings and the initial camera.

    Parameters
    ----------
    volume : Volume, str or None
        A Volume, a file or ``phantom:NAME[:SIZE]`` (as ``vkvol render`` takes it), or None for
        the MRI head.
    scene : path, optional
        A scene file or a vkvol image; ``options`` win over it, as flags do.
    options : dict
        Scene keys (``mode="iso"``, ``iso=["0.5"]``, ``tf="ct-bone"``, ``size=(256, 256)``).
    """

    def __init__(self, volume=None, scene=None, options: dict | None = None, args=None, given=None):
        options = dict(options or {})
        if args is None:
            args = default_args()
            apply_options(args, options)
            if scene is not None:
                args.scene = str(scene)
            given = set(options)
        fields = schema.scene_fields()
        arguments.apply_scene(args, fields, set(given or ()))
        if arguments.scene_entries(args) is not None:  # docs/multivolume.md
            raise VkvolError("the viewer shows one volume; render a scene of several with vkvol render")
        self.in_memory = isinstance(volume, Volume)
        if self.in_memory:
            self.volume = volume
        else:
            if volume is not None:
                args.volume = str(volume)
            self.volume = arguments.load_volume(args)
        self.args = args
        self.iso_given = args.iso  # kept while a mode that takes no iso values is shown
        self.shaded_given = {k: getattr(args, k) for k in SHADED_KEYS}  # kept likewise
        self.settings = self.build(args)
        self.camera = arguments.make_camera(args, self.volume)

    def _settings_args(self, args):
        if not self.in_memory:
            return args
        # make_lights adds the fill light to the default scene (no volume named); a Volume the
        # caller handed over is not that scene, and `vkvol render VOLUME --scene` agrees.
        named = copy.copy(args)
        named.volume = named.volume or "(in-memory volume)"
        return named

    def build(self, args):
        """The RenderSettings of ``args`` (VkvolError if the combination is invalid)."""
        return arguments.render_settings(self._settings_args(args), self.volume)

    def change(self, **keys) -> None:
        """Set scene keys and rebuild the settings; nothing changes when they are invalid."""
        args = copy.copy(self.args)
        for k, v in keys.items():
            setattr(args, k, v)
        settings = self.build(args)
        self.args, self.settings = args, settings

    def cycle(self, key: str, choices, current) -> str:
        """Switch to the choice after ``current`` that makes a valid scene (skipping others);
        returns its name."""
        choices = list(choices)
        start = choices.index(current) if current in choices else -1
        for k in range(1, len(choices) + 1):
            choice = choices[(start + k) % len(choices)]
            try:
                self.change(**self._keys_for(key, choice))
            except VkvolError:
                continue
            return str(choice)
        raise VkvolError(f"no {key} works with this scene")

    def remember(self, keys) -> None:
        """Take the current values of ``keys`` as the scene's own (after the user set them), so
        that a mode switch sets them aside and brings them back."""
        if "iso" in keys:
            self.iso_given = self.args.iso
        for k in SHADED_KEYS:
            if k in keys:
                self.shaded_given[k] = getattr(self.args, k)

    def switch(self, key: str, choice) -> None:
        """Show ``choice`` for ``key`` (``mode``, ``gradient``, ``tf``, ``lighting``, ``env``), as
        the keys and controls do (a mode without iso values drops them, a TF preset replaces a
        colour map); VkvolError if the scene does not take it."""
        keys = self._keys_for(key, choice)
        self.change(**keys)
        if key != "mode":
            self.remember(keys)

    def _keys_for(self, key: str, choice) -> dict:
        if key == "mode":
            info = RENDER_MODES[choice]
            keys = {"mode": choice, "iso": self.iso_given if info.takes_iso else None}
            for k, off in SHADED_KEYS.items():
                # the path tracer takes a phase function (its medium's), not the rest
                takes = info.composites or (k == "phase" and choice == "pathtrace")
                keys[k] = self.shaded_given[k] if takes else off
            return keys
        if key == "tf":
            return {"tf": choice, "cmap": None}
        if key == "lighting":
            return dict(dict(LIGHTINGS)[choice])
        if key == "env":
            return {"env": choice}
        return {key: choice}

    # the switches the keys and controls use
    def next_mode(self) -> str:
        return self.cycle("mode", RENDER_MODES, self.args.mode)

    def next_gradient(self) -> str:
        return self.cycle("gradient", GRADIENTS, self.args.gradient)

    def next_tf(self) -> str:
        return self.cycle("tf", PRESETS, self.args.tf or "default")

    def next_lighting(self) -> str:
        current = next((name for name, keys in LIGHTINGS
                        if all(getattr(self.args, k) == v for k, v in keys.items())), None)
        return self.cycle("lighting", [name for name, _ in LIGHTINGS], current)

    def next_env(self) -> str:
        return self.cycle("env", ENVIRONMENTS, self.args.env)

    def next_shadows(self) -> str:
        """Shadows none -> volume -> rays -> none; VkvolError (the settings' words) when the
        scene takes none of them (a projection, the path tracer, a 2D TF)."""
        choices = list(SHADOW_CYCLE)
        current = self.args.shadows if self.args.shadows in choices else "none"
        choice = choices[(choices.index(current) + 1) % len(choices)]
        self.switch("shadows", choice)
        return choice

    def toggle_ao(self) -> bool:
        """Ambient occlusion on/off; VkvolError when the scene cannot take it."""
        self.switch("ao", not self.args.ao)
        return bool(self.args.ao)

    # scene text
    def scene(self, camera: Camera, size) -> dict:
        """The scene keys that reproduce the view of ``camera`` at ``size``."""
        args = copy.copy(self.args)
        for key in CAMERA_KEYS:
            setattr(args, key, None)
        args.camera_pos, args.camera_target, args.up = camera.position, camera.target, camera.up
        if camera.ortho_height is not None:
            args.ortho = float(camera.ortho_height)
        else:
            args.fov = float(camera.fov)
        args.size = tuple(int(v) for v in size)
        args.scene = None
        return arguments.effective_scene(args, schema.scene_fields())

    def scene_text(self, camera: Camera, size) -> str:
        comment = "A vkvol scene written by the viewer; render it with: vkvol render --scene FILE.toml -o OUT.png"
        if self.in_memory:
            comment += (f"\nThe viewer was given an in-memory volume ({self.volume.name}): name its file with "
                        "vkvol render VOLUME --scene FILE.toml")
        return to_toml(self.scene(camera, size), comment)

    def scene_json(self, camera: Camera, size) -> str:
        return to_json(self.scene(camera, size), compact=True)
