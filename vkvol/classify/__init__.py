"""classify: value -> colour and opacity. Transfer functions with their presets and files,
the classification (2D TF, gradient opacity, window), label tables and colour-table files,
channels, and empty-space skipping tables. Plain numpy."""
