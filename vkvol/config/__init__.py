"""Floor 8, config: words -> objects. The schema every flag and scene-file key is generated from,
the parsers of typed values and scene files."""
