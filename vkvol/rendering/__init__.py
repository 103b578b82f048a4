"""rendering: the glue between frames and ``gpu``. The ``Renderer`` facade and its parts (device,
programs, resident volumes, outputs, executors, segments, progressive accumulation, probes), bricked
and segmented rendering, sort-last compositing, several volumes per sample, and the small numpy
reference ray caster."""
