"""util: pure helpers every wing may use (math3d transforms, atomic file writes, slab
iteration over lazy arrays, OpenImageIO image files). Imports only vkvol.errors."""
