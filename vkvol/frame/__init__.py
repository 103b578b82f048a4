"""frame: settings + volume facts + camera -> one frame (parameters, specialization
constants, the passes with what each reads and writes), and why a frame would be blank.
Pure numpy: nothing here touches the GPU."""
