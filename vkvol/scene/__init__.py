"""Floor 5, scene: what is rendered and how. The plain scene objects (camera, lights, shading, iso
surfaces, planes) and ``RenderSettings``, validated once in the library's words."""
