"""Frame-parallel rendering on Dask distributed: one persistent Renderer per worker (a
``WorkerPlugin``), one task per frame, results written on the client, atomically."""

from __future__ import annotations

import logging
import sys
import uuid

from tqdm import tqdm

from ..errors import VkvolError
from ..rendering.result import save
from ..util.imageio import check_output_path
from .jobs import Session, normalize

PLUGIN = "vkvol-renderer"


def require_distributed():
    try:  # distributed: the "cluster" extra
        import distributed
    except ImportError:
        raise VkvolError("rendering on a Dask cluster needs the distributed package: "
                         "pip install 'vkvol[cluster]'") from None
    return distributed


def _worker_plugin_base():
    try:  # distributed: the "cluster" extra (without it the plugin is a plain class)
        from distributed import WorkerPlugin
    except ImportError:
        return object
    return WorkerPlugin


class RendererPlugin(_worker_plugin_base()):
    """A Dask worker plugin that gives its worker one :class:`~vkvol.distributed.jobs.Session`
    (a Renderer with its own Vulkan context, and the last volumes it loaded) from ``setup`` to
    ``teardown``, which closes it.

    Parameters
    ----------
    device, validation
        As :class:`vkvol.Renderer` takes them (``device`` may differ per node through
        ``VKVOL_DEVICE``).
    """

    name = PLUGIN

    def __init__(self, device=None, validation=None):
        self.device, self.validation = device, validation
        self.session = None

    def setup(self, worker):
        self.session = Session(self.device, self.validation)
        self.session.open()  # a device problem shows at registration, not in the first frame

    def teardown(self, worker):
        if self.session is not None:
            self.session.close()
            self.session = None


def worker_session() -> Session:
    """The Session of the worker this task runs on."""
    # distributed: the "cluster" extra (a task runs on a Dask worker, so it is installed)
    from distributed import get_worker
    plugin = get_worker().plugins.get(PLUGIN)
    if plugin is None or plugin.session is None:
        raise VkvolError("this Dask worker has no vkvol renderer; render through vkvol.distributed.render_many")
    return plugin.session


def _render_task(job: dict):
    result = worker_session().render(job)
    result.aov = {}  # only the image travels back
    return result


def _stats(dask_worker=None):
    plugin = dask_worker.plugins.get(PLUGIN)
    return None if plugin is None or plugin.session is None else plugin.session.stats()


def worker_stats(client) -> dict:
    """``{worker address: {"opened", "lost", "frames"}}``: renderers each worker opened, lost
    devices, frames rendered."""
    return client.run(_stats)


def register(client, device=None, validation=None) -> None:
    """Give every worker of ``client`` (and every worker that joins later) a Renderer."""
    plugin = RendererPlugin(device, validation)
    if hasattr(client, "register_plugin"):
        client.register_plugin(plugin, name=PLUGIN)
    else:  # distributed < 2023.9
        client.register_worker_plugin(plugin, name=PLUGIN)


def local_client(workers: int):
    """A Client of a new LocalCluster of ``workers`` processes with one thread each (one Vulkan
    context per process); close both with ``client.close(); client.cluster.close()``."""
    distributed = require_distributed()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise VkvolError(f"workers must be a positive integer, got {workers!r}")
    # No dashboard; its HTTP server (health checks) on a free port, not 8787, which another
    # cluster on this machine may hold.
    cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       dashboard_address=None, scheduler_kwargs={"dashboard_address": ":0"},
                                       silence_logs=logging.ERROR)
    return distributed.Client(cluster)


def connect(address: str, timeout: float = 10.0):
    """A Client of the scheduler at ``address`` (``tcp://HOST:8786``), waiting ``timeout`` seconds."""
    distributed = require_distributed()
    try:
        return distributed.Client(address, timeout=f"{timeout}s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise VkvolError(f"cannot reach the Dask scheduler at {address}: {exc} (expected e.g. "
                         "tcp://HOST:8786)") from None


def _progress(total: int, setting):
    return tqdm(total=total, desc="vkvol batch", unit="frame", file=sys.stderr,
                disable=total <= 1 or setting is False or setting is None and not sys.stderr.isatty(),
                delay=0.0 if setting else 1.0)


def render_many(client, scenes, outputs=None, *, retries: int = 2, progress=False, device=None,
                validation=None, register_plugin: bool = True, session: Session | None = None):
    """Render many scenes, one task per frame, on a Dask cluster (or serially in this process).

    Each worker keeps one Renderer (:class:`RendererPlugin`) and its last volumes, so the frames
    of one volume upload it once per worker. A frame depends only on its scene, so the images
    equal a serial render's bit for bit.

    Parameters
    ----------
    client : distributed.Client or None
        None renders here, one frame after another (the reference the cluster must equal).
    scenes : iterable of dict
        Scenes as the keys of a scene file (``{"volume": "phantom:sphere:64", "size": [64, 64],
        "azimuth": 30}``); :func:`vkvol.distributed.jobs.load_scene` reads one from a file,
        ``turntable`` and ``sweep`` expand one into many.
    outputs : list of str, optional
        One image file per scene, written on the client as each frame arrives (atomically:
        :func:`vkvol.save`); then the paths are returned. Default: the RenderResults.
    retries : int
        Times a failed task is tried again (a lost device, a worker that died).
    progress : bool or None
        A progress bar on stderr: True always, None once the batch runs over a second on a
        terminal, False never.
    device, validation
        Each worker's Renderer's (its precision is each scene's ``precision``).
    register_plugin : bool
        Register the worker plugin (False: the caller did, with :func:`register`).
    session : Session, optional
        Serial only: the Session (renderer and volumes) to render in and keep open, so that
        later batches reuse it as a worker's does; default a new one, closed at the end.

    Returns
    -------
    list
        The RenderResults, or the ``outputs`` written, in the order of ``scenes``.

    Raises
    ------
    VkvolError
        A scene that does not check, an output that cannot be written, or a frame that failed
        after its retries (the first such error, the other tasks cancelled).
    """
    jobs = [normalize(s, f"scene {i}") for i, s in enumerate(scenes)]
    if outputs is not None:
        outputs = [str(o) for o in outputs]
        if len(outputs) != len(jobs):
            raise VkvolError(f"{len(jobs)} scenes but {len(outputs)} outputs")
        for o in outputs:
            check_output_path(o)
    results = [None] * len(jobs)

    def done(i, result):
        if outputs is None:
            results[i] = result
        else:
            save(outputs[i], result)
            results[i] = outputs[i]

    with _progress(len(jobs), progress) as bar:
        if client is None:
            _render_here(jobs, done, bar, session, device, validation)
        else:
            _render_on(client, jobs, done, bar, retries, register_plugin, device, validation)
    return results


def _render_here(jobs: list, done, bar, session: Session | None, device, validation) -> None:
    """:func:`render_many` without a cluster: each job in turn, in ``session`` (kept open) or a
    new Session (closed at the end); ``done(i, result)`` takes each frame."""
    own = session is None
    session = Session(device, validation) if own else session
    try:
        for i, job in enumerate(jobs):
            done(i, session.render(job))
            bar.update()
    finally:
        if own:
            session.close()


def _render_on(client, jobs: list, done, bar, retries: int, register_plugin: bool, device, validation) -> None:
    """:func:`render_many` on ``client``'s cluster: one task per job, ``done(i, result)`` called
    as each arrives; the first failure cancels the other tasks."""
    distributed = require_distributed()
    if register_plugin:
        register(client, device, validation)
    batch = uuid.uuid4().hex[:8]
    futures = [client.submit(_render_task, job, key=f"vkvol-frame-{batch}-{i}", retries=retries, pure=False)
               for i, job in enumerate(jobs)]
    index = {f.key: i for i, f in enumerate(futures)}
    try:
        for future in distributed.as_completed(futures):
            done(index[future.key], future.result())
            bar.update()
            future.release()
    except BaseException:
        client.cancel(futures)
        raise
