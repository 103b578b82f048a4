"""sources: where samples come from. ``Volume`` and its upload plan, phantoms, multiscale
pyramids and every file reader (``sources.formats``). Plain numpy."""
