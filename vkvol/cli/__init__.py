"""cli: the command line. ``main`` (dispatch to the command bodies, signals), the command bodies
(render, info, batch), frame-sequence and video output, and the first-pixel bench's timed child.
The parser itself is :mod:`vkvol.config.parser`. Nothing in vkvol imports this wing."""
