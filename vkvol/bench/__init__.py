"""bench: ``vkvol bench`` and its parts (gradient modes, shadows, time to first pixel,
the distributed bench), their JSON, Markdown and plots."""
