"""config: words -> objects. The schema every flag and scene-file key is generated from, the
argparse parser built from it, parsed flags -> volume, camera and settings, scene files and their
volume entries, and the parsers of typed values."""
