"""Floor 8, render: the glue between frames and ``gpu``. The ``Renderer`` facade and its parts,
bricked and segmented rendering, sort-last compositing, several volumes per sample, and the
small numpy reference ray caster."""
