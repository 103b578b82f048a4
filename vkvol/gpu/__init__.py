"""The only part of vkvol that talks to Vulkan.

It takes arrays, bytes, dtypes and ints, and knows nothing of volumes, cameras or transfer
functions. Importing vkvol does not import this package; the renderer loads it on first use.
"""

from .commands import Submitter, Timestamps, buffer_barrier
from .context import Context, Faults, Resource, VulkanError, vulkan_error
from ..errors import DeviceError
from .image import (SAMPLED, STORAGE, STORAGE_SAMPLED, Image, Sampler, check_extent_3d, format_supported,
                    upload_slabs_together)
from .frame import buffer_usage, prepare_storage, run_accumulate, run_once, run_sweep, run_to_host, run_to_image
from .memory import Buffer
from .pipeline import DescriptorSet, PipelineCache, Program, dispatch

__all__ = ["Buffer", "Context", "DescriptorSet", "DeviceError", "Image", "PipelineCache", "Program",
           "Faults", "Resource", "SAMPLED", "STORAGE", "STORAGE_SAMPLED", "Sampler", "Submitter", "Timestamps",
           "buffer_barrier", "buffer_usage", "check_extent_3d", "dispatch", "format_supported",
           "prepare_storage", "run_accumulate", "run_once", "run_sweep", "run_to_host", "run_to_image", "upload_slabs_together",
           "VulkanError", "vulkan_error"]
