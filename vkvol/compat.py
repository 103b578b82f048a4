"""Old module paths of vkvol 0.1 (41 flat modules) -> the wings they moved to in 0.2.

``import vkvol.renderer``, ``from vkvol.layout import SPEC``, ``vkvol.diagnostics.blank_reasons``
and the like keep working for one release: each old name resolves, on first use, to the object at
its new home, with a DeprecationWarning that names the home. CHANGELOG.md lists every entry of
:data:`MOVED`. Nothing inside vkvol uses these paths (tests/test_structure.py); the old modules are
made here as empty modules whose attributes are looked up in the table.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import types
import warnings

# old module -> {new module: names}: generated once from the 0.1 tree and the 0.2 tree.
MOVED: dict[str, dict[str, tuple[str, ...]]] = {
    'vkvol.atomic': {
        'vkvol.util.atomic': ('FILE_MODE', 'PendingFile', 'check_writable', 'temp_path', 'write_atomic',
            'write_bytes', 'write_text',),
    },
    'vkvol.bench': {
        'vkvol.bench.harness': ('DEFAULTS', 'ENV_IRRADIANCE_SIZE', 'ENV_REPEAT', 'ENV_SIZES',
            'HEAD_ZOOM', 'PHANTOM_WINDOW', 'PROBE', 'QUICK', 'QUICK_ENV_SIZES', 'QUICK_PROBE',
            'REFERENCE_GRADIENT', 'REFERENCE_STEP_DIVISOR', 'SCHEMA', 'SceneSpec', 'WARMUP',
            'angular_error_deg', 'bench_command', 'env_irradiance_times', 'format_env_irradiance',
            'image_error', 'interleaved_ratios', 'normal_error_stats', 'parse_modes', 'parse_scenes',
            'parse_size', 'run_benchmark', 'theoretical_fetches',),
        'vkvol.config.bench_flags': ('DEFAULT_SCENES', 'DEFAULT_STEP', 'add_arguments',),
    },
    'vkvol.bench_plot': {
        'vkvol.bench.plot': ('LABEL_LINES', 'PLOT_FORMATS', 'SHEET_GAP', 'contact_sheet', 'display_rgb',
            'draw_label', 'label_height', 'require_matplotlib', 'sheet_size', 'write_plot',),
    },
    'vkvol.bench_report': {
        'vkvol.bench.report': ('HEADERS', 'format_markdown', 'format_table', 'git_commit', 'json_safe',
            'write_json', 'write_markdown',),
    },
    'vkvol.bench_shadows': {
        'vkvol.bench.shadows': ('BENCH_LIGHT', 'DIFFUSE', 'RESOLUTIONS', 'RMSE_TARGETS',
            'env_sampling_bench', 'error_stats', 'format_shadow_table', 'majorant_bench',
            'pathtrace_bench', 'run_shadow_bench', 'transmittance',),
    },
    'vkvol.bench_ttfp': {
        'vkvol.bench.ttfp': ('REPORT_KEYS', 'STAGES', 'TARGET_S', 'format_ttfp', 'run_ttfp',),
        'vkvol.cli.timed': ('child_main',),
    },
    'vkvol.bricked': {
        'vkvol.rendering.bricked': ('AUTO_BRICK_SIZE', 'LazyBrick', 'Placement', 'UNBOUNDED',
            'WholeVolume', 'auto_brick_size', 'brick_box', 'brick_volume', 'check_settings',
            'default_ghost', 'ghost_voxels', 'plan', 'segment_params', 'visibility_order',
            'whole_camera', 'whole_facts',),
    },
    'vkvol.channels': {
        'vkvol.classify.channels': ('CHANNEL_COLORS', 'COLOR_RAMP', 'Channel', 'DEFAULT_COLORS',
            'LUMINANCE', 'MAX_CHANNELS', 'brick_ranges', 'channels_from_text', 'check_channels',
            'check_combination', 'color_tf', 'default_rgba_window', 'describe', 'fill_channels',
            'opacity_inputs', 'parse_channel_map', 'skip_bricks',),
    },
    'vkvol.classification': {
        'vkvol.classify.classification': ('Classification', 'TransferFunction2D', 'auto_window',),
    },
    'vkvol.cli': {
        'vkvol.config.parser': ('BATCH_EXAMPLES', 'BENCH_EXAMPLES', 'DEFAULT_OUTPUT', 'INFO_EXAMPLES',
            'MAIN_EXAMPLES', 'NOT_SCENE', 'RENDER_EXAMPLES', 'VIEW_EXAMPLES', 'VIEW_EXCLUDED',
            'add_scene_arguments', 'build_parser', 'given_options', 'join_signed_values', 'parse',
            'scene_fields',),
        'vkvol.cli.main': ('TERMINATING_SIGNALS', 'Terminated',),
        'vkvol.errors': ('one_line',),
    },
    'vkvol.cli_parsers': {
        'vkvol.config.parsers': ('parse_box', 'parse_pairs', 'resolve_tf',),
    },
    'vkvol.colorspace': {
        'vkvol.classify.colorspace': ('COLOR_SPACES', 'check_ascending', 'check_color_points',
            'check_color_space', 'check_domain', 'check_opacity_points', 'check_unit', 'eval_color',
            'eval_opacity', 'interpolate_color',),
    },
    'vkvol.commands': {
        'vkvol.config.arguments': ('ALTERNATIVES', 'AOV_NAMES', 'DEFAULT_AZIMUTH', 'DEFAULT_HEAD_ZOOM',
            'apply_scene', 'effective_scene', 'load_scene', 'load_volume', 'make_camera', 'make_labels',
            'make_lights', 'make_tf', 'make_tf2d', 'multiscale_level', 'render_settings',
            'scene_entries', 'value_range', 'warn_if_blank',),
        'vkvol.cli.commands': ('PROGRESS_DELAY_S', 'batch_command', 'describe_labels', 'describe_scene',
            'describe_volume_file', 'info_command', 'open_output', 'render_command',),
    },
    'vkvol.compositing': {
        'vkvol.rendering.compositing': ('COMPOSITE_MODES', 'PROJECTION_MODES', 'Segment', 'classify',
            'composite_rgba', 'composite_segments', 'merge_projections', 'over', 'projection_rgba',),
    },
    'vkvol.diagnostics': {
        'vkvol.frame.diagnostics': ('blank_reasons', 'check_extent',),
    },
    'vkvol.distributed.bench': {
        'vkvol.bench.distributed': ('chunked', 'main',),
    },
    'vkvol.envmap': {
        'vkvol.lighting.envmap': ('BUILTINS', 'CubeMap', 'FACE_NAMES', 'builtin_environment',
            'cross_to_cube', 'cube_to_latlong', 'direction_to_face_st', 'face_directions',
            'latlong_directions', 'latlong_to_cube', 'mip_level_for_roughness', 'reflection_mip_count',
            'reflection_mips', 'texel_solid_angles',),
        'vkvol.lighting.irradiance': ('EXACT_SOURCE_SIZE', 'IRRADIANCE_METHODS', 'irradiance_cube',
            'irradiance_exact', 'irradiance_from_sh', 'sh9_basis', 'sh9_project', 'source_moments',),
        'vkvol.lighting.envload': ('load_environment', 'load_faces',),
    },
    'vkvol.envsample': {
        'vkvol.lighting.envsample': ('LUMINANCE', 'pdf', 'sample', 'sampling_table', 'texel_weights',),
    },
    'vkvol.formats': {
        'vkvol.sources.formats': ('SUPPORTED', 'describe', 'describe_formats', 'load',),
    },
    'vkvol.formats._common': {
        'vkvol.sources.formats._common': ('AXIS_TOLERANCE', 'Loaded', 'axis_aligned', 'check_size',
            'fail', 'natural_key', 'one_line', 'patient_frame', 'require', 'rescale',),
    },
    'vkvol.formats.colortable': {
        'vkvol.classify.colortable': ('MAX_BYTES', 'parse', 'read', 'write_slicer',),
    },
    'vkvol.formats.dicom': {
        'vkvol.sources.formats.dicom': ('is_dicom', 'read',),
    },
    'vkvol.formats.nifti': {
        'vkvol.sources.formats.nifti': ('read',),
    },
    'vkvol.formats.npy': {
        'vkvol.sources.formats.npy': ('read',),
    },
    'vkvol.formats.nrrd': {
        'vkvol.sources.formats.nrrd': ('read',),
    },
    'vkvol.formats.omezarr': {
        'vkvol.sources.formats.omezarr': ('is_omezarr', 'read', 'read_multiscale',),
    },
    'vkvol.formats.raw': {
        'vkvol.sources.formats.raw': ('read',),
    },
    'vkvol.formats.tiff': {
        'vkvol.sources.formats.tiff': ('SUFFIXES', 'read',),
    },
    'vkvol.formats.vti': {
        'vkvol.sources.formats.vti': ('read',),
    },
    'vkvol.formats.zarrfolder': {
        'vkvol.sources.formats.zarrfolder': ('is_zarr', 'read',),
    },
    'vkvol.imageio': {
        'vkvol.util.imageio': ('check_output_path', 'display_pixels', 'encode_png', 'read_image',
            'read_metadata', 'srgb_decode', 'srgb_encode', 'write_image',),
    },
    'vkvol.labels': {
        'vkvol.classify.labels': ('CYCLE', 'Label', 'LabelTable', 'check_label', 'check_label_range',
            'cycle_color', 'label_brick_values', 'label_counts', 'label_events', 'overlay_brick_values',
            'parse_label_list',),
    },
    'vkvol.layout': {
        'vkvol.contract.layout': ('ALPHA_EPS', 'BRICK_MINMAX', 'BRICK_OCCUPIED', 'BRICK_OCCUPIED_VALUE',
            'BRICK_PARAMS', 'BRICK_SIZE', 'CAMERA_PARAMS', 'CHANNEL_PARAMS', 'CLIP_PARAMS', 'Counter',
            'Crop', 'ENUMS', 'ENV_PARAMS', 'ENV_SAMPLE_PARAMS', 'GRADIENT_ORACLE', 'GRADIENT_PARAMS',
            'GradientMode', 'GradientOf', 'IMAGE_PARAMS', 'ISO_PARAMS', 'LABEL_MASK',
            'LABEL_MASK_PARAMS', 'LABEL_PARAMS', 'LABEL_TABLE_WIDTH', 'LEAN_MODULES', 'LEAN_SPEC',
            'LIGHT', 'LIGHTING_PARAMS', 'LIGHT_SWEEP', 'LIGHT_SWEEP_ONLY_SPEC', 'LIGHT_SWEEP_PARAMS',
            'LabelSource', 'MARCH_PARAMS', 'MAX_CHANNELS', 'MAX_CLIP_PLANES', 'MAX_ENV_VOLUMES',
            'MAX_EVENTS', 'MAX_INT_SHININESS', 'MAX_ISO', 'MAX_LABEL', 'MAX_LIGHTS',
            'MAX_SHADOW_VOLUMES', 'MULTIVOLUME', 'MULTIVOLUME_ONLY_SPEC', 'MULTIVOLUME_PARAMS',
            'MV_MAX_VOLUMES', 'MV_VOLUME', 'N_COUNTERS', 'ORACLE_PARAMS', 'PATH_PARAMS', 'PRECOMPUTE',
            'PRECOMPUTE_PARAMS', 'PROBE', 'PROBE_PARAMS', 'RAYCAST', 'RENDER_PARAMS', 'RenderMode',
            'SCATTER_PARAMS', 'SEGMENT_PARAMS', 'SET_MAIN', 'SHADER_LAYOUTS', 'SHADOW_PARAMS', 'SPEC',
            'STRUCTS', 'Scattering', 'SpecularModel', 'TF2D_ROWS', 'TF2D_WIDTH', 'TF_ROWS', 'TF_WIDTH',
            'VOLUME_PARAMS', 'lean_module', 'render_params', 'spec_id',),
        'vkvol.contract.descriptors': ('Binding', 'Kind', 'ShaderLayout',),
        'vkvol.contract.std140': ('Field', 'Struct',),
        'vkvol.contract.glsl': ('glsl_header',),
    },
    'vkvol.majorants': {
        'vkvol.lighting.majorants': ('brick_majorants',),
    },
    'vkvol.math3d': {
        'vkvol.util.math3d': ('look_at_basis', 'normalize', 'rotation_about', 'world_to_env',),
    },
    'vkvol.modes': {
        'vkvol.contract.modes': ('GRADIENTS', 'GRADIENT_BY_ENUM', 'GRADIENT_OF', 'GradientInfo',
            'RENDER_MODES', 'RenderModeInfo', 'SHADOWS', 'SHADOW_RESOLUTIONS', 'SPECULAR_MODELS',
            'ShadowInfo', 'glsl_header', 'gradient', 'render_mode',),
    },
    'vkvol.multiscale': {
        'vkvol.sources.multiscale': ('Level', 'Multiscale', 'format_bytes', 'parse_level',
            'parse_size',),
        'vkvol.rendering.progressive': ('render_progressive',),
    },
    'vkvol.multivolume': {
        'vkvol.config.entries': ('ENTRY_KEYS', 'check_entries', 'describe_entries', 'entry_is_path',
            'scene_volume_of',),
        'vkvol.scene.volumes': ('GRADIENTS', 'MAX_VOLUMES', 'MODES', 'Scene', 'SceneVolume', 'as_scene',
            'placement',),
        'vkvol.rendering.multivolume': ('MultiVolumeFrames',),
        'vkvol.frame.scene': ('SceneFrame', 'default_scene_camera', 'pack_scene',),
        'vkvol.rendering.bricked': ('check_settings',),
    },
    'vkvol.paraview': {
        'vkvol.classify.paraview': ('COLOR_SPACE_NAMES', 'DOMAIN_KEY', 'read', 'read_preset', 'write',),
    },
    'vkvol.passes': {
        'vkvol.frame.lights': ('AO_STEPS', 'ENV_OCCLUSION_DIRECTIONS', 'LIGHT_LOOKBACK',
            'MAX_PT_OPACITY', 'SHADOW_BIAS', 'env_volume_directions', 'light_grid',),
        'vkvol.frame.facts': ('Frame', 'Pass', 'VolumeFacts',),
        'vkvol.frame.pack': ('classify_tables', 'fill_clip', 'fill_labels', 'fill_volume',
            'integer_power', 'opacity_roots', 'pack_frame', 'row_stride',),
    },
    'vkvol.phantoms': {
        'vkvol.sources.phantoms': ('ANALYTIC', 'AnalyticField', 'CELLS', 'CELLS_PEAK', 'DEFAULT',
            'LABEL_PHANTOM', 'MAX_PHANTOM_SIZE', 'ML_ALPHA', 'ML_FM', 'NAMES', 'TORUS_R', 'TORUS_TUBE',
            'analytic_field', 'cells', 'head_segmentation', 'label_phantom', 'label_phantom_table',
            'phantom',),
    },
    'vkvol.presets': {
        'vkvol.classify.presets': ('PRESETS', 'PresetSpec', 'lookup',),
    },
    'vkvol.reference': {
        'vkvol.rendering.reference': ('ALPHA_EPS', 'blinn_phong', 'brick_ranges', 'central_gradient',
            'classify', 'jitter01', 'pcg_hash', 'render', 'resolve_lights', 'trilinear',),
    },
    'vkvol.renderer': {
        'vkvol.rendering.probes': ('PROBE_FORMATS',),
        'vkvol.rendering.result': ('RenderResult',),
        'vkvol.rendering.renderer': ('Renderer',),
        'vkvol.rendering.resident': ('VOLUME_BUDGET',),
        'vkvol.scene.framing': ('default_camera',),
        'vkvol.rendering.programs': ('pipeline_cache_dir',),
    },
    'vkvol.scene': {
        'vkvol.scene.objects': ('Camera', 'Iso', 'LIGHT_KINDS', 'Light', 'Plane', 'SPECULAR_MODELS',
            'Shading', 'parse_crop',),
    },
    'vkvol.scenefile': {
        'vkvol.config.scenefile': ('IMAGE_EXTENSIONS', 'METADATA_KEY', 'SCENE_EXTENSIONS',
            'check_writable', 'load', 'merge', 'save', 'to_json', 'to_toml',),
    },
    'vkvol.schema': {
        'vkvol.config.schema': ('BATCH_FIELDS', 'Field', 'FieldError', 'KINDS', 'MAGNITUDE',
            'NON_NEGATIVE', 'POSITIVE', 'RENDER', 'RENDER_FIELDS', 'Range', 'UNIT', 'scene_fields',),
    },
    'vkvol.settings': {
        'vkvol.scene.settings': ('ENV_SAMPLING', 'Environment', 'MAX_AO_SAMPLES', 'MAX_BOUNCES',
            'MAX_IMAGE_SIDE', 'MAX_SPP', 'RenderSettings', 'STEP_RANGE', 'parse_size',),
    },
    'vkvol.skipping': {
        'vkvol.classify.skipping': ('STORED_QUANTUM', 'brick_values', 'decode_ordered', 'empty_radius',
            'event_intervals', 'ordered_init', 'visible_segments',),
        'vkvol.scene.screen': ('screen_rect',),
    },
    'vkvol.slabs': {
        'vkvol.util.slabs': ('SLAB_BYTES', 'data_range', 'gather', 'is_lazy', 'iter_slabs', 'read_slab',
            'release_pages', 'shared_mapping', 'slab_depth',),
    },
    'vkvol.transfer': {
        'vkvol.classify.transfer': ('TransferFunction', 'parse_opacity',),
    },
    'vkvol.upload': {
        'vkvol.sources.upload': ('UPLOAD_SLAB_BYTES', 'Upload', 'gradient_scale',),
    },
    'vkvol.video': {
        'vkvol.cli.video': ('ImageFrames', 'VIDEO_EXTENSIONS', 'VideoFile', 'oiio_writes_gif',
            'open_output',),
    },
    'vkvol.viewer.interactive': {
        'vkvol.viewer.refine': ('BATCH_S',),
        'vkvol.viewer.canvas': ('BUTTONS', 'CANVASES',),
    },
    'vkvol.volume': {
        'vkvol.sources.volume': ('Orientation', 'SUPPORTED_DTYPES', 'Volume',),
    },
}

# old module -> {name: new module}: the lookup MOVED is written for.
_HOMES = {old: {name: new for new, names in table.items() for name in names} for old, table in MOVED.items()}


def new_home(old_module: str, name: str) -> str:
    """The module ``name`` of ``old_module`` (a 0.1 path) lives in now; KeyError if none."""
    return _HOMES[old_module][name]


def _resolve(old_module: str, name: str):
    try:
        home = new_home(old_module, name)
    except KeyError:
        raise AttributeError(f"module {old_module!r} has no attribute {name!r}") from None
    warnings.warn(f"{old_module}.{name} moved to {home}.{name} (vkvol 0.2, see CHANGELOG.md)",
                  DeprecationWarning, stacklevel=3)
    return getattr(importlib.import_module(home), name)


class OldModule(types.ModuleType):
    """A 0.1 module path: every attribute is looked up at its new home."""

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        return _resolve(self.__name__, name)

    def __dir__(self):
        return sorted(_HOMES.get(self.__name__, {}))


class OldPathFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds the 0.1 module paths that are no module of 0.2 (last on sys.meta_path, so a real
    module always wins)."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname in MOVED or any(old.startswith(fullname + ".") for old in MOVED):
            return importlib.machinery.ModuleSpec(fullname, self, is_package=True)
        return None

    def create_module(self, spec):
        module = OldModule(spec.name)
        module.__path__ = []     # a package, so old submodules (vkvol.formats.nrrd) import too
        return module

    def exec_module(self, module):
        pass


def _package_getattr(package: str):
    def __getattr__(name):
        return _resolve(package, name)
    return __getattr__


def install() -> None:
    """Put the finder last on sys.meta_path (once) and let the 0.2 packages whose path was a 0.1
    module (vkvol.scene, vkvol.bench, vkvol.cli: the finder never sees them, the package is
    found first) answer their old names."""
    if not any(isinstance(f, OldPathFinder) for f in sys.meta_path):
        sys.meta_path.append(OldPathFinder())
    for package in ("vkvol.scene", "vkvol.bench", "vkvol.cli"):
        if package in MOVED:
            module = importlib.import_module(package)
            if "__getattr__" not in vars(module):
                module.__getattr__ = _package_getattr(package)


def old_module(name: str):
    """``vkvol.<name>`` of 0.1 as a module (the package face's ``__getattr__`` uses it)."""
    full = f"vkvol.{name}"
    if full in MOVED or any(old.startswith(full + ".") for old in MOVED):
        return importlib.import_module(full)
    return None
