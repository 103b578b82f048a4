"""The one exception type vkvol raises for problems the user can fix.

The CLI catches :class:`VkvolError` and prints its message as one line; anything else escaping is
a bug in vkvol and shows a traceback only under ``--debug``.
"""


class VkvolError(Exception):
    """A problem with the user's input, files or machine, described in words the user can act on."""


class DeviceError(VkvolError):
    """The Vulkan driver is missing, refused a request, or the validation layer reported an error."""


def one_line(text: str) -> str:
    """``text`` with line breaks and other unprintable characters escaped (``\\n``, ``\\x0b``):
    messages quote what the user gave, and an error must stay one line on stderr."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))
