"""scene: what is rendered and how. The plain scene objects (camera, lights, shading, iso
surfaces, planes), ``RenderSettings`` (validated once, in the library's words), the ``Scene`` of
several volumes, the default camera framing a volume and a box's screen rectangle."""
