"""Floor 12, cli: the command line. ``main`` (the parser of every subcommand, signals), the
command bodies (render, info, batch) and video output. Nothing in vkvol imports it."""
