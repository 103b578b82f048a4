"""One call at a time on a renderer, and its device's errors in one line."""

from __future__ import annotations

import functools

from ..errors import DeviceError, VkvolError


def serialized(method=None, *, needs_open: bool = True):
    """Run a public :class:`~vkvol.rendering.renderer.Renderer` method under the renderer's ``lock``,
    one call at a time, and give Vulkan errors one line (a :class:`DeviceError`); when the device
    is lost, the renderer closes (everything on the device is gone) and says so."""
    if method is None:
        return functools.partial(serialized, needs_open=needs_open)

    @functools.wraps(method)
    def serialized_method(self, *args, **kwargs):
        with self.lock:
            self.resident.free_pending()
            if needs_open and self.ctx.closed:
                raise VkvolError("this Renderer " + ("closed when its Vulkan device was lost" if self.ctx.lost
                                                     else "is closed") + "; create a new one")
            try:
                return method(self, *args, **kwargs)
            except self.gpu.VulkanError as exc:
                error = self.gpu.vulkan_error(self.ctx, exc)
            except DeviceError as exc:
                if not self.ctx.lost:
                    raise
                error = exc
            if self.ctx.lost and not self.ctx.closed:
                try:
                    self.close()
                except Exception:
                    pass  # the loss is the error to report
                error = DeviceError(f"{error}: this Renderer has closed; try again with a new one "
                                    "(with a smaller image or volume if it recurs)")
            raise error from None
    return serialized_method
