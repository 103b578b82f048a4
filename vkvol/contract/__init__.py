"""contract: the host<->shader contract. ``layout`` declares every std140 struct, binding,
set, specialization constant and shader enum once (``std140`` and ``descriptors`` are the rules
they are declared by); ``modes`` holds one table per family of modes. ``glsl`` and ``modes`` emit
the generated GLSL headers (tools/compile_shaders.py)."""
