"""Descriptor-set layouts, pipeline layouts and compute pipelines built from vkvol.contract.layout."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import vulkan as vk

from ..util.atomic import write_bytes
from ..errors import VkvolError
from ..contract.descriptors import Kind, ShaderLayout
from .context import Context, Resource
from .shader import Specialization, load_spirv

DESCRIPTOR_TYPE = {
    Kind.UNIFORM: vk.VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER,
    Kind.SAMPLED: vk.VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER,
    Kind.STORAGE_IMAGE: vk.VK_DESCRIPTOR_TYPE_STORAGE_IMAGE,
    Kind.STORAGE_BUFFER: vk.VK_DESCRIPTOR_TYPE_STORAGE_BUFFER,
}


# VK_PIPELINE_CREATE_DISPATCH_BASE_BIT (Vulkan 1.1): the binding has only the KHR alias, as None.
_DISPATCH_BASE = 0x00000010


class Program(Resource):
    """A shader module with its descriptor-set layout and pipeline layout.

    Pipelines for each specialization are created on demand and cached; they are children of
    the program and destroyed with it.
    """

    kind = "program"

    def __init__(self, ctx: Context, shader_layout: ShaderLayout, spv_name: str, cache=None,
                 dispatch_base: bool = False):
        super().__init__(ctx)
        self.shader_layout = shader_layout
        # Pipelines that may be dispatched with a base workgroup (frame.run_sweep) must say so.
        self.flags = _DISPATCH_BASE if dispatch_base else 0
        self.cache = cache
        code = load_spirv(spv_name)
        minfo = vk.VkShaderModuleCreateInfo(codeSize=len(code), pCode=code)
        self.module = vk.vkCreateShaderModule(ctx.device, minfo, None)
        self.own(vk.vkDestroyShaderModule, self.module)
        bindings = [vk.VkDescriptorSetLayoutBinding(binding=b.binding, descriptorType=DESCRIPTOR_TYPE[b.kind],
                                                    descriptorCount=1,
                                                    stageFlags=vk.VK_SHADER_STAGE_COMPUTE_BIT)
                    for b in shader_layout.bindings]
        linfo = vk.VkDescriptorSetLayoutCreateInfo(bindingCount=len(bindings), pBindings=bindings)
        self.set_layout = vk.vkCreateDescriptorSetLayout(ctx.device, linfo, None)
        self.own(vk.vkDestroyDescriptorSetLayout, self.set_layout)
        set_layouts = [self.set_layout]
        plinfo = vk.VkPipelineLayoutCreateInfo(setLayoutCount=1, pSetLayouts=set_layouts)
        self.pipeline_layout = vk.vkCreatePipelineLayout(ctx.device, plinfo, None)
        self.own(vk.vkDestroyPipelineLayout, self.pipeline_layout)
        self._pipelines: dict[tuple, object] = {}
        ctx.register(self)

    def pipeline(self, constants: dict[int, int]):
        """The compute pipeline for these specialization constants (created once)."""
        key = tuple(sorted(constants.items()))
        if key not in self._pipelines:
            spec = Specialization(constants)
            name = b"main"
            stage = vk.VkPipelineShaderStageCreateInfo(stage=vk.VK_SHADER_STAGE_COMPUTE_BIT,
                                                       module=self.module, pName=name,
                                                       pSpecializationInfo=spec.info)
            info = vk.VkComputePipelineCreateInfo(stage=stage, layout=self.pipeline_layout,
                                                  basePipelineIndex=-1, flags=self.flags)
            infos = [info]
            cache = self.cache.handle if self.cache is not None else vk.VK_NULL_HANDLE
            handle = vk.vkCreateComputePipelines(self.ctx.device, cache, 1, infos, None)[0]
            self.own(vk.vkDestroyPipeline, handle)
            self._pipelines[key] = handle
            self.ctx.count_children("pipeline", 1)
            del spec, stage, info, infos  # kept alive until here on purpose
        return self._pipelines[key]

    def pipeline_count(self) -> int:
        """How many pipelines (specialization variants) this program has created and still holds."""
        return len(self._pipelines)

    def destroy(self) -> None:
        pipelines, self._pipelines = self._pipelines, {}
        if self.alive:  # the pipelines' handles are among them and go with super().destroy()
            self.ctx.count_children("pipeline", -len(pipelines))
        super().destroy()


class PipelineCache(Resource):
    """A VkPipelineCache, optionally seeded from and saved to a file in ``directory``, so that a
    second process skips shader compilation.

    The file is named after :meth:`Context.cache_identity` (device, driver version, UUIDs), so
    another GPU or driver never reads it; a file the driver rejects is ignored. Reading and
    writing failures are ignored too: the cache only saves time.
    """

    kind = "pipeline_cache"

    def __init__(self, ctx: Context, directory: str | os.PathLike | None = None):
        super().__init__(ctx)
        self.path = None
        initial = b""
        if directory is not None:
            name = hashlib.sha256(ctx.cache_identity()).hexdigest()[:24]
            self.path = Path(directory) / f"pipelines-{name}.bin"
            try:
                initial = self.path.read_bytes()
            except OSError:
                pass
        self._saved = initial
        data = vk.ffi.from_buffer(initial) if initial else vk.ffi.NULL
        info = vk.VkPipelineCacheCreateInfo(initialDataSize=len(initial), pInitialData=data)
        try:
            self.handle = vk.vkCreatePipelineCache(ctx.device, info, None)
        except vk.VkError:  # a corrupt file: start empty
            info = vk.VkPipelineCacheCreateInfo()
            self.handle = vk.vkCreatePipelineCache(ctx.device, info, None)
        self.own(vk.vkDestroyPipelineCache, self.handle)
        ctx.register(self)

    def data(self) -> bytes:
        size = vk.ffi.new("size_t*")
        fn = vk.lib.vkGetPipelineCacheData
        fn(self.ctx.device, self.handle, size, vk.ffi.NULL)
        buf = vk.ffi.new("char[]", size[0])
        fn(self.ctx.device, self.handle, size, buf)
        return bytes(vk.ffi.buffer(buf, size[0]))

    @property
    def saved(self) -> bytes:
        """The cache data as last read from or written to the file (b"" when none was)."""
        return self._saved

    def save(self) -> bool:
        """Write the cache to its file when it holds something new (atomically: write a
        temporary file, then rename). Returns whether a file was written."""
        if self.path is None or not self.alive:
            return False
        data = self.data()
        if data == self._saved:
            return False
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            write_bytes(self.path, data, "pipeline cache")
        except (OSError, VkvolError):
            return False  # a cache that cannot be written only costs the next process compile time
        self._saved = data
        return True


class DescriptorSet(Resource):
    """One descriptor set of a program's layout, in a pool of its own."""

    kind = "descriptor_set"

    def __init__(self, program: Program):
        ctx = program.ctx
        super().__init__(ctx)
        self.program = program
        counts: dict[int, int] = {}
        for b in program.shader_layout.bindings:
            t = DESCRIPTOR_TYPE[b.kind]
            counts[t] = counts.get(t, 0) + 1
        sizes = [vk.VkDescriptorPoolSize(type=t, descriptorCount=n) for t, n in counts.items()]
        pinfo = vk.VkDescriptorPoolCreateInfo(maxSets=1, poolSizeCount=len(sizes), pPoolSizes=sizes)
        self.pool = vk.vkCreateDescriptorPool(ctx.device, pinfo, None)
        self.own(vk.vkDestroyDescriptorPool, self.pool)
        set_layouts = [program.set_layout]
        ainfo = vk.VkDescriptorSetAllocateInfo(descriptorPool=self.pool, descriptorSetCount=1,
                                               pSetLayouts=set_layouts)
        self.handle = vk.vkAllocateDescriptorSets(ctx.device, ainfo)[0]
        self._bound: dict[int, tuple] = {}
        ctx.register(self)

    def update(self, resources: dict[str, tuple]) -> None:
        """Point bindings at resources; ``resources[name]`` is ``(buffer,)``, ``(image, sampler)``
        or ``(image,)`` for storage images. Unchanged bindings are not rewritten."""
        writes, keep = [], []
        for name, res in resources.items():
            b = self.program.shader_layout[name]
            key = tuple(r.uid for r in res)  # unique per resource, unlike id() or handles
            if self._bound.get(b.binding) == key:
                continue
            self._bound[b.binding] = key
            t = DESCRIPTOR_TYPE[b.kind]
            if b.kind in (Kind.UNIFORM, Kind.STORAGE_BUFFER):
                info = [vk.VkDescriptorBufferInfo(buffer=res[0].handle, offset=0, range=res[0].size)]
                w = vk.VkWriteDescriptorSet(dstSet=self.handle, dstBinding=b.binding, descriptorCount=1,
                                            descriptorType=t, pBufferInfo=info)
            else:
                image = res[0]
                sampler = res[1].handle if len(res) > 1 else None
                layout = (vk.VK_IMAGE_LAYOUT_GENERAL if b.kind == Kind.STORAGE_IMAGE
                          else vk.VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL)
                info = [vk.VkDescriptorImageInfo(sampler=sampler, imageView=image.view, imageLayout=layout)]
                w = vk.VkWriteDescriptorSet(dstSet=self.handle, dstBinding=b.binding, descriptorCount=1,
                                            descriptorType=t, pImageInfo=info)
            keep.append(info)
            writes.append(w)
        if writes:
            vk.vkUpdateDescriptorSets(self.ctx.device, len(writes), writes, 0, None)

    def bind(self, cmd) -> None:
        sets = [self.handle]
        vk.vkCmdBindDescriptorSets(cmd, vk.VK_PIPELINE_BIND_POINT_COMPUTE, self.program.pipeline_layout,
                                   0, 1, sets, 0, None)


def dispatch(cmd, pipeline, groups) -> None:
    vk.vkCmdBindPipeline(cmd, vk.VK_PIPELINE_BIND_POINT_COMPUTE, pipeline)
    vk.vkCmdDispatch(cmd, *[int(g) for g in groups])
