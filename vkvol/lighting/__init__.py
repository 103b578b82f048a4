"""lighting: light that is not a plain lamp. Environment cube maps, their irradiance and
reflection mips, the environment sampling table and the path tracer's majorants. Plain numpy."""
