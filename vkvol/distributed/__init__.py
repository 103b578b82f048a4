"""Rendering on Dask distributed (``pip install 'vkvol[cluster]'``; docs/scaling.md).

Frame-parallel: :func:`render_many` sends one task per frame to a cluster whose workers each
keep one Renderer (:class:`RendererPlugin`); ``vkvol batch`` is its command line.
Data-parallel, sort-last: :func:`render_chunked` renders a dask array's chunks (with ghost
voxels) where they live and composites the partial images front to back on the client.

Importing this package needs neither ``distributed`` nor libvulkan: both load when used.
"""

from __future__ import annotations

from .chunked import render_chunked
from .cluster import RendererPlugin, connect, local_client, register, render_many, worker_stats
from .jobs import Session, load_scene, normalize, sweep, turntable

__all__ = ["RendererPlugin", "Session", "connect", "load_scene", "local_client", "normalize", "register",
           "render_chunked", "render_many", "sweep", "turntable", "worker_stats"]
