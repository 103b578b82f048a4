"""Floor 1, contract: the host<->shader contract. ``layout`` declares every std140 struct, binding,
set, specialization constant and shader enum once; ``modes`` holds one table per family of modes.
Both emit the generated GLSL headers (tools/compile_shaders.py)."""
