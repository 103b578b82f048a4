"""The Vulkan instance, device and queue, and the registry of every object created on them.

A :class:`Context` owns the instance, the debug messenger, the logical device, one compute
queue and a command pool. Every other Vulkan object is a :class:`Resource` registered with the
context that created it: the resource destroys itself (idempotently, handle swapped out first),
and ``Context.close()`` destroys whatever is still alive, newest first, before the device.
``Context.live_counts()`` tells how many objects of each kind exist, which the lifetime tests use;
each resource's ``uid`` is unique within its context and never reused.
"""

from __future__ import annotations

import itertools
import os
import weakref
from collections import Counter

from ..errors import DeviceError

try:  # the cffi binding dlopens libvulkan at import time
    import vulkan as vk
except OSError as exc:  # pragma: no cover - depends on the machine
    vk = None
    _IMPORT_ERROR = str(exc)
else:
    _IMPORT_ERROR = ""

# The base class of the binding's exceptions for error results (VK_ERROR_*), for owners outside
# gpu/ that turn them into one line with vulkan_error().
VulkanError = vk.VkError if vk is not None else ()

NO_DRIVER = ("no Vulkan loader found (libvulkan.so.1); on Debian install libvulkan1 and "
             "mesa-vulkan-drivers (CPU rendering with lavapipe)")
VALIDATION_LAYER = "VK_LAYER_KHRONOS_validation"

_DEVICE_TYPE_RANK = {  # lower is preferred when VKVOL_DEVICE is not set
    "discrete": 0, "integrated": 1, "virtual": 2, "cpu": 3, "other": 4}


def _require_vulkan():
    if vk is None:
        raise DeviceError(NO_DRIVER)


# The binding keeps one Python debug callback for the whole process (a module global it sets when a
# messenger is created), so with two contexts the second would receive the first's messages. Every
# context's messenger calls _route_message instead, with the context's key as pUserData.
_MESSAGE_TARGETS: "weakref.WeakValueDictionary[int, Context]" = weakref.WeakValueDictionary()
_MESSAGE_KEYS = itertools.count(1)


def _route_message(severity, types, data, user_data):
    ctx = _MESSAGE_TARGETS.get(int(vk.ffi.cast("uintptr_t", user_data)))
    if ctx is not None:
        ctx._on_message(severity, types, data, user_data)
    return vk.VK_FALSE  # the binding needs an int; VK_FALSE: do not abort the call


class Faults:
    """Fault injection for tests: make a later device-memory allocation fail as out of device
    memory, or a later queue submission report a lost device, the way a driver would (the
    binding's ``VkErrorOutOfDeviceMemory`` / ``VkErrorDeviceLost``, raised where the real call
    would return it). Each armed fault fires once.

    ``ctx.faults.arm("alloc", n)`` fails the n-th ``vkAllocateMemory`` from now (1: the next);
    ``arm("submit", n)`` the n-th ``vkQueueSubmit``. ``counts[event]`` says how many of each have
    happened on this context. The ``VKVOL_FAULT`` environment variable arms faults when a context
    is created, counted from its creation: ``VKVOL_FAULT=alloc:12`` or ``submit:3`` (commas
    separate several), so a test can fault a ``vkvol`` subprocess.
    """

    EVENTS = ("alloc", "submit")

    def __init__(self, spec: str = ""):
        self.counts: Counter = Counter()
        self._at: dict[str, int] = {}
        for part in filter(None, (p.strip() for p in spec.split(","))):
            event, _, nth = part.partition(":")
            try:
                self.arm(event, int(nth))
            except ValueError:
                raise DeviceError(f"VKVOL_FAULT={spec!r}: expected EVENT:N with EVENT one of "
                                  f"{', '.join(self.EVENTS)} and N a positive integer") from None

    def arm(self, event: str, nth: int = 1) -> None:
        if event not in self.EVENTS or nth < 1:
            raise ValueError(f"fault event must be one of {self.EVENTS} and nth >= 1")
        self._at[event] = self.counts[event] + nth

    def disarm(self) -> None:
        self._at.clear()

    @property
    def armed(self) -> bool:
        return bool(self._at)

    def hit(self, event: str) -> None:
        """Count one ``event``; raise the binding's error when an armed fault is due."""
        self.counts[event] += 1
        if self._at.get(event) == self.counts[event]:
            del self._at[event]
            raise vk.VkErrorOutOfDeviceMemory() if event == "alloc" else vk.VkErrorDeviceLost()


def vulkan_error(ctx: "Context | None", exc: BaseException) -> DeviceError:
    """The one-line DeviceError for an error result the binding raised (a :data:`VulkanError`);
    a lost device marks ``ctx.lost``."""
    name = type(exc).__name__
    where = f" on {ctx.device_name}" if ctx is not None and getattr(ctx, "device_name", None) else ""
    if isinstance(exc, vk.VkErrorDeviceLost):
        if ctx is not None:
            ctx.lost = True
        return DeviceError(f"the Vulkan device{where} was lost (a driver crash or reset)")
    if isinstance(exc, (vk.VkErrorOutOfDeviceMemory, vk.VkErrorOutOfHostMemory)):
        return DeviceError(f"out of {'device' if isinstance(exc, vk.VkErrorOutOfDeviceMemory) else 'host'} "
                           f"memory{where}; use a smaller volume or image")
    return DeviceError(f"Vulkan call failed{where}: {name.removeprefix('Vk')}")


def _device_type_name(t: int) -> str:
    return {vk.VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU: "discrete",
            vk.VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU: "integrated",
            vk.VK_PHYSICAL_DEVICE_TYPE_VIRTUAL_GPU: "virtual",
            vk.VK_PHYSICAL_DEVICE_TYPE_CPU: "cpu"}.get(t, "other")


class Resource:
    """Base of every Vulkan object vkvol creates: one owner, destroyed once.

    Subclasses hand each handle to :meth:`own` (``(destroy_fn, handle)`` pairs, destroyed in
    reverse order) and call ``ctx.register(self)`` once the handles exist.

    Attributes
    ----------
    uid : int
        Unique among the resources of its context, in creation order, never reused (unlike
        ``id()`` or a Vulkan handle); set by ``Context.register``, -1 before. A cache key that
        must change when a resource is replaced uses it.
    """

    kind = "resource"

    def __init__(self, ctx: "Context"):
        self.ctx = ctx
        self.uid = -1
        self._handles: list[tuple] = []

    def own(self, destroy_fn, handle, first: bool = False) -> None:
        """Destroy ``handle`` with ``destroy_fn`` when this resource goes; ``first``: after every
        other handle (memory freed after the image or buffer bound to it)."""
        if first:
            self._handles.insert(0, (destroy_fn, handle))
        else:
            self._handles.append((destroy_fn, handle))

    @property
    def alive(self) -> bool:
        """Whether any handle is still owned (not yet destroyed)."""
        return bool(self._handles)

    def take_handles(self) -> list[tuple]:
        """The owned ``(destroy_fn, handle)`` pairs, handed over once: swapped out first, so a
        second destroy finds nothing."""
        handles, self._handles = self._handles, []
        return handles

    def destroy(self) -> None:
        handles = self.take_handles()
        if not handles:
            return
        for destroy_fn, handle in reversed(handles):
            destroy_fn(self.ctx.device, handle, None)
        self.ctx.unregister(self)

    def __del__(self):  # safety net only; owners call destroy()
        try:
            if self._handles and not self.ctx.closed:
                self.destroy()
        except Exception:
            pass


class Context:
    """Instance, physical device, logical device, compute queue and command pool.

    Parameters
    ----------
    validation : bool, optional
        Enable ``VK_LAYER_KHRONOS_validation`` with a debug-utils messenger. Default: the
        ``VKVOL_VALIDATION`` environment variable (``1`` turns it on).
    device : str, optional
        Index or case-insensitive name substring of the physical device. Default: the
        ``VKVOL_DEVICE`` environment variable, else the first discrete or integrated GPU, else
        whatever exists (lavapipe on a machine without a GPU).
    """

    def __init__(self, validation: bool | None = None, device: str | None = None):
        _require_vulkan()
        if validation is None:
            validation = os.environ.get("VKVOL_VALIDATION", "") not in ("", "0")
        self.validation = bool(validation)
        self.closed = False
        # Set when the driver reports VK_ERROR_DEVICE_LOST: nothing but destruction works then.
        self.lost = False
        self.messages: list[tuple[str, str]] = []  # (severity, text) from the validation layer
        self._registry: "weakref.WeakValueDictionary[int, Resource]" = weakref.WeakValueDictionary()
        self._uids = itertools.count()
        self._live: Counter = Counter()
        self.instance = None
        self.device = None
        self._messenger = None
        self.faults = Faults(os.environ.get("VKVOL_FAULT", ""))
        try:
            self._create_instance()
            self._pick_physical_device(device if device is not None else os.environ.get("VKVOL_DEVICE"))
            self._create_device()
        except Exception:
            self.close()
            raise

    # -- creation -----------------------------------------------------------------------------

    def _create_instance(self):
        layers = []
        extensions = []
        if self.validation:
            available = {p.layerName for p in vk.vkEnumerateInstanceLayerProperties()}
            if VALIDATION_LAYER not in available:
                raise DeviceError("the Vulkan validation layer is not installed; on Debian install "
                                  "vulkan-validationlayers (or render without --validate)")
            layers = [VALIDATION_LAYER]
            extensions = [vk.VK_EXT_DEBUG_UTILS_EXTENSION_NAME]
        app = vk.VkApplicationInfo(pApplicationName="vkvol", applicationVersion=1,
                                   pEngineName="vkvol", engineVersion=1,
                                   apiVersion=vk.VK_MAKE_VERSION(1, 1, 0))
        info = vk.VkInstanceCreateInfo(pApplicationInfo=app,
                                       enabledLayerCount=len(layers), ppEnabledLayerNames=layers,
                                       enabledExtensionCount=len(extensions),
                                       ppEnabledExtensionNames=extensions)
        try:
            self.instance = vk.vkCreateInstance(info, None)
        except vk.VkErrorIncompatibleDriver:
            raise DeviceError("no Vulkan driver found; on Debian install mesa-vulkan-drivers "
                              "(lavapipe renders on the CPU)") from None
        if self.validation:
            self._message_key = next(_MESSAGE_KEYS)
            _MESSAGE_TARGETS[self._message_key] = self
            self._user_data = vk.ffi.cast("void *", self._message_key)  # kept for our lifetime
            severity = (vk.VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT
                        | vk.VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT)
            types = (vk.VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT
                     | vk.VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT
                     | vk.VK_DEBUG_UTILS_MESSAGE_TYPE_PERFORMANCE_BIT_EXT)
            minfo = vk.VkDebugUtilsMessengerCreateInfoEXT(messageSeverity=severity, messageType=types,
                                                          pfnUserCallback=_route_message,
                                                          pUserData=self._user_data)
            create = vk.vkGetInstanceProcAddr(self.instance, "vkCreateDebugUtilsMessengerEXT")
            self._destroy_messenger = vk.vkGetInstanceProcAddr(self.instance,
                                                               "vkDestroyDebugUtilsMessengerEXT")
            self._messenger = create(self.instance, minfo, None)

    def _on_message(self, severity, types, data, user_data):
        text = vk.ffi.string(data.pMessage).decode("utf-8", "replace")
        level = "error" if severity & vk.VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT else "warning"
        self.messages.append((level, text))

    def _pick_physical_device(self, wanted):
        try:
            devices = list(vk.vkEnumeratePhysicalDevices(self.instance))
        except vk.VkError:
            devices = []
        if not devices:
            raise DeviceError("no Vulkan device found; on Debian install mesa-vulkan-drivers "
                              "(lavapipe renders on the CPU)")
        props = [vk.vkGetPhysicalDeviceProperties(d) for d in devices]
        names = [p.deviceName for p in props]
        # Every device by index, as --device N / VKVOL_DEVICE=N count them (vkvol info lists them).
        self.devices = [(n, _device_type_name(p.deviceType)) for n, p in zip(names, props)]
        if wanted not in (None, ""):
            if str(wanted).isdigit():
                index = int(wanted)
                if index >= len(devices):
                    raise DeviceError(f"device {wanted} (--device / VKVOL_DEVICE): only {len(devices)} device(s): "
                                      + ", ".join(f"{i}: {n}" for i, n in enumerate(names)))
            else:
                matches = [i for i, n in enumerate(names) if str(wanted).lower() in n.lower()]
                if not matches:
                    raise DeviceError(f"device {wanted!r} (--device / VKVOL_DEVICE) matches no device; have: "
                                      + ", ".join(names))
                index = matches[0]
        else:
            index = min(range(len(devices)),
                        key=lambda i: (_DEVICE_TYPE_RANK[_device_type_name(props[i].deviceType)], i))
        self.physical_device = devices[index]
        self.device_index = index
        self.properties = props[index]
        self._limits = props[index].limits
        self.device_name = names[index]
        self.device_type = _device_type_name(props[index].deviceType)
        self.memory_properties = vk.vkGetPhysicalDeviceMemoryProperties(self.physical_device)
        families = vk.vkGetPhysicalDeviceQueueFamilyProperties(self.physical_device)
        compute = [i for i, f in enumerate(families) if f.queueFlags & vk.VK_QUEUE_COMPUTE_BIT]
        if not compute:
            raise DeviceError(f"device {self.device_name} has no compute queue")
        self.queue_family = compute[0]
        self.timestamp_bits = families[self.queue_family].timestampValidBits

    def _create_device(self):
        priorities = [1.0]
        qinfo = vk.VkDeviceQueueCreateInfo(queueFamilyIndex=self.queue_family, queueCount=1,
                                           pQueuePriorities=priorities)
        qinfos = [qinfo]
        features = vk.VkPhysicalDeviceFeatures()
        info = vk.VkDeviceCreateInfo(queueCreateInfoCount=1, pQueueCreateInfos=qinfos,
                                     pEnabledFeatures=features)
        self.device = vk.vkCreateDevice(self.physical_device, info, None)
        self.queue = vk.vkGetDeviceQueue(self.device, self.queue_family, 0)
        pinfo = vk.VkCommandPoolCreateInfo(
            flags=vk.VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT, queueFamilyIndex=self.queue_family)
        self.command_pool = vk.vkCreateCommandPool(self.device, pinfo, None)

    # -- facts ----------------------------------------------------------------------------------

    @property
    def driver_version(self) -> str:
        v = self.properties.driverVersion
        return f"{vk.VK_VERSION_MAJOR(v)}.{vk.VK_VERSION_MINOR(v)}.{vk.VK_VERSION_PATCH(v)}"

    @property
    def api_version(self) -> str:
        v = self.properties.apiVersion
        return f"{vk.VK_VERSION_MAJOR(v)}.{vk.VK_VERSION_MINOR(v)}.{vk.VK_VERSION_PATCH(v)}"

    @property
    def driver_info(self) -> str:
        """The driver's own name and version (e.g. ``llvmpipe: Mesa 22.3.6``), from
        VkPhysicalDeviceDriverProperties: Mesa's ``driverVersion`` number does not encode the
        Mesa release, so two lavapipe builds look alike without it. Empty where unsupported."""
        driver = vk.VkPhysicalDeviceDriverProperties()
        props2 = vk.VkPhysicalDeviceProperties2(pNext=driver)
        try:
            vk.vkGetPhysicalDeviceProperties2(self.physical_device, props2)
        except vk.VkError:
            return ""
        name = vk.ffi.string(driver.driverName).decode("utf-8", "replace")
        info = vk.ffi.string(driver.driverInfo).decode("utf-8", "replace")
        return f"{name}: {info}" if name or info else ""

    def cache_identity(self) -> bytes:
        """What a pipeline cache made on this device depends on: vendor, device, driver version,
        the device and driver UUIDs and the pipeline-cache UUID."""
        ids = vk.VkPhysicalDeviceIDProperties()
        props2 = vk.VkPhysicalDeviceProperties2(pNext=ids)
        vk.vkGetPhysicalDeviceProperties2(self.physical_device, props2)
        p = self.properties
        parts = [str(v).encode() for v in (p.vendorID, p.deviceID, p.driverVersion)]
        parts += [bytes(vk.ffi.buffer(u)) for u in (ids.deviceUUID, ids.driverUUID, p.pipelineCacheUUID)]
        return b"\0".join(parts)

    # Plain numbers from VkPhysicalDeviceLimits, so no caller outside gpu/ reads the cffi struct.

    @property
    def max_image_dimension_2d(self) -> int:
        return int(self._limits.maxImageDimension2D)

    @property
    def max_image_dimension_3d(self) -> int:
        return int(self._limits.maxImageDimension3D)

    @property
    def max_compute_workgroup_invocations(self) -> int:
        """Most invocations in one workgroup (the product of local_size_x/y/z)."""
        return int(self._limits.maxComputeWorkGroupInvocations)

    @property
    def max_compute_workgroup_size(self) -> tuple[int, int, int]:
        """Largest local_size per axis (x, y, z)."""
        return tuple(int(v) for v in self._limits.maxComputeWorkGroupSize)

    @property
    def max_compute_workgroup_count(self) -> tuple[int, int, int]:
        """Most workgroups one dispatch may launch per axis (x, y, z)."""
        return tuple(int(v) for v in self._limits.maxComputeWorkGroupCount)

    @property
    def max_storage_buffer_range(self) -> int:
        """Largest range, in bytes, one storage-buffer descriptor may cover."""
        return int(self._limits.maxStorageBufferRange)

    @property
    def max_uniform_buffer_range(self) -> int:
        return int(self._limits.maxUniformBufferRange)

    @property
    def timestamp_period_ns(self) -> float:
        return float(self._limits.timestampPeriod)

    def device_local_heap_bytes(self) -> int:
        """Size of the largest device-local memory heap (all memory on lavapipe)."""
        mp = self.memory_properties
        sizes = [mp.memoryHeaps[i].size for i in range(mp.memoryHeapCount)
                 if mp.memoryHeaps[i].flags & vk.VK_MEMORY_HEAP_DEVICE_LOCAL_BIT]
        return int(max(sizes or [mp.memoryHeaps[0].size]))

    def memory_type_heap_bytes(self, index: int) -> int:
        """Size of the heap memory type ``index`` allocates from."""
        mp = self.memory_properties
        return int(mp.memoryHeaps[mp.memoryTypes[index].heapIndex].size)

    def memory_type(self, type_bits: int, wanted: int, fallback: int = 0) -> int:
        """Index of a memory type allowed by ``type_bits`` with the ``wanted`` property flags."""
        mp = self.memory_properties
        for flags in (wanted, fallback):
            for i in range(mp.memoryTypeCount):
                if type_bits & (1 << i) and (mp.memoryTypes[i].propertyFlags & flags) == flags:
                    return i
        raise DeviceError(f"device {self.device_name} has no suitable memory type")

    # -- registry -------------------------------------------------------------------------------

    def register(self, res: Resource) -> None:
        res.uid = next(self._uids)
        self._registry[res.uid] = res
        self._live[res.kind] += 1

    def unregister(self, res: Resource) -> None:
        self._registry.pop(res.uid, None)
        self._live[res.kind] -= 1

    def count_children(self, kind: str, delta: int) -> None:
        """Count objects a resource owns beyond its own registration (a program's pipelines,
        destroyed with it), so that ``live_counts()`` shows them too."""
        self._live[kind] += delta

    def live_counts(self) -> dict[str, int]:
        """Number of live Vulkan objects by kind (buffer, image, pipeline, ...)."""
        return {k: v for k, v in self._live.items() if v}

    # -- validation -----------------------------------------------------------------------------

    def check(self) -> None:
        """Raise DeviceError if the validation layer reported an error since the last check."""
        errors = [m for level, m in self.messages if level == "error"]
        self.messages.clear()
        if errors:
            raise DeviceError(f"Vulkan validation error: {errors[0]}"
                              + (f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""))

    def wait_idle(self) -> None:
        if self.device is not None and not self.lost:
            try:
                vk.vkDeviceWaitIdle(self.device)
            except vk.VkError as exc:
                raise vulkan_error(self, exc) from None

    # -- teardown -------------------------------------------------------------------------------

    def close(self) -> None:
        """Destroy every object still alive (newest first), then the device and instance."""
        if self.closed:
            return
        self.closed = True
        if self.device is not None:
            try:
                if not self.lost:
                    vk.vkDeviceWaitIdle(self.device)
            except vk.VkError:  # a lost device: destroying is all that is left to do
                self.lost = True
            for key in sorted(self._registry.keys(), reverse=True):
                res = self._registry.get(key)
                if res is not None:
                    res.destroy()
            vk.vkDestroyCommandPool(self.device, self.command_pool, None)
            vk.vkDestroyDevice(self.device, None)
            self.device = None
        if self._messenger is not None:
            self._destroy_messenger(self.instance, self._messenger, None)
            self._messenger = None
        if self.instance is not None:
            vk.vkDestroyInstance(self.instance, None)
            self.instance = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass
