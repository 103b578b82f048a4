"""Frame-parallel rendering on Dask distributed (issue 16 part 4; docs/scaling.md).

Contract: ``vkvol.distributed.render_many(client, scenes)`` renders one task per frame on a
cluster whose workers each keep one Renderer (a WorkerPlugin, closed at teardown); the images
equal a serial render's bit for bit, and a serial ``vkvol batch`` writes the same bytes as
``vkvol render --scene`` for each frame (the independent peer: the render command's own path).
A task whose device is lost is retried on a fresh Renderer and still gives the same image.
The cluster is a LocalCluster of 2 worker processes, each with its own Vulkan context.
"""

from __future__ import annotations

import numpy as np
import pytest

from vkvol.cli import main as cli
from vkvol.errors import DeviceError, VkvolError

distributed = pytest.importorskip("distributed", reason="distributed not installed (pip install 'vkvol[cluster]')")

import vkvol.distributed as vd  # noqa: E402

SCENES = [dict(volume="phantom:sphere:24", size=[24, 20], azimuth=a) for a in (0.0, 100.0, 200.0)] + [
    dict(volume="phantom:torus:24", size=[24, 20], mode="mip", tf="grayscale", elevation=-30.0),
    dict(volume="phantom:marschner-lobb:24", size=[20, 24], mode="iso", iso=["0.5"], azimuth=10.0)]


@pytest.fixture(scope="module")
def client():
    c = vd.local_client(2)
    c.wait_for_workers(2, timeout=120)
    yield c
    cluster = c.cluster
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def serial():
    return vd.render_many(None, SCENES)


def _write_scene(path, text):
    path.write_text(text)
    return str(path)


def test_cluster_frames_equal_serial_bit_for_bit(client, serial):
    """Five scenes of three volumes and three modes on 2 workers: every RGBA array identical to
    the serial render's, each worker opened exactly one Renderer, and the frames add up."""
    results = vd.render_many(client, SCENES)
    assert len(results) == len(serial)
    for got, want in zip(results, serial):
        assert got.rgba.dtype == np.float32 and got.rgba.shape == want.rgba.shape
        assert np.array_equal(got.rgba, want.rgba)
        assert got.metadata["vkvol:scene"] == want.metadata["vkvol:scene"]
    assert np.count_nonzero(serial[0].rgba[..., 3]) > 50  # the frames show something
    stats = vd.worker_stats(client)
    assert len(stats) == 2
    assert all(s["opened"] == 1 and s["lost"] == 0 for s in stats.values())


def test_a_lost_device_is_retried_on_a_fresh_renderer(client, serial):
    """Each worker's next queue submission reports a lost device (injected through the
    Context's fault hook): the first frame each worker takes fails, its Renderer closes, the
    task is retried and renders on a new Renderer, with the serial image; without retries the
    DeviceError reaches the caller as one line."""
    before = vd.worker_stats(client)

    def arm(dask_worker):
        dask_worker.plugins["vkvol-renderer"].session.open().ctx.faults.arm("submit", 1)
    client.run(arm)
    results = vd.render_many(client, SCENES, retries=2, register_plugin=False)
    for got, want in zip(results, serial):
        assert np.array_equal(got.rgba, want.rgba)
    after = vd.worker_stats(client)
    lost = sum(after[w]["lost"] - before[w]["lost"] for w in after)
    assert lost >= 1  # at least one worker met its fault (both, unless one took no frame)
    assert all(after[w]["opened"] - before[w]["opened"] == after[w]["lost"] - before[w]["lost"] for w in after)

    client.run(arm)
    with pytest.raises(DeviceError) as err:
        vd.render_many(client, SCENES[:1], retries=0, register_plugin=False)
    assert "\n" not in str(err.value) and "lost" in str(err.value)
    client.run(lambda dask_worker: dask_worker.plugins["vkvol-renderer"].session.open().ctx.faults.disarm())


def test_outputs_written_atomically_on_the_client_equal_serial_files(client, serial, tmp_path):
    """With outputs, each frame is one complete file (no temporaries left), byte-identical to
    the serial results saved with vkvol.save."""
    import vkvol
    serial_dir, cluster_dir = tmp_path / "serial", tmp_path / "cluster"
    serial_dir.mkdir()
    cluster_dir.mkdir()
    names = [f"f{i}.png" for i in range(len(SCENES))]
    for n, result in zip(names, serial):
        vkvol.save(serial_dir / n, result)
    paths = vd.render_many(client, SCENES, [cluster_dir / n for n in names], progress=True)
    assert paths == [str(cluster_dir / n) for n in names]
    assert sorted(p.name for p in cluster_dir.iterdir()) == sorted(names)
    for n in names:
        assert (cluster_dir / n).read_bytes() == (serial_dir / n).read_bytes()


def test_plugin_closes_its_renderer_at_teardown():
    """The plugin's lifecycle without a cluster: setup opens one Renderer, teardown closes it."""
    plugin = vd.RendererPlugin()
    plugin.setup(worker=None)
    renderer = plugin.session.renderer
    assert not renderer.ctx.closed
    plugin.teardown(worker=None)
    assert renderer.ctx.closed and plugin.session is None


def test_batch_serial_writes_the_bytes_of_vkvol_render(tmp_path, monkeypatch):
    """``vkvol batch s.toml --turntable 3`` (serial) writes, for frame k, the same file as
    ``vkvol render --scene s.toml --azimuth 60+120k``; a flag after the scene overrides it."""
    monkeypatch.chdir(tmp_path)
    scene = _write_scene(tmp_path / "s.toml", 'volume = "phantom:sphere:24"\nsize = [32, 32]\nstep = 0.5\n')
    assert cli.main(["batch", scene, "--turntable", "3", "--size", "20x16", "-o", "b_{frame}.png"]) == 0
    for k in range(3):
        assert cli.main(["render", "--scene", scene, "--size", "20x16", "--azimuth", str(60 + 120 * k),
                         "-o", f"r_{k}.png"]) == 0
        assert (tmp_path / f"b_{k}.png").read_bytes() == (tmp_path / f"r_{k}.png").read_bytes()


@pytest.mark.slow
def test_batch_on_local_workers_with_a_sweep(tmp_path, monkeypatch, capsys):
    """``--workers 2 --sweep step=...`` writes one file per (scene, value), named by the
    pattern, equal to the serial batch's."""
    monkeypatch.chdir(tmp_path)
    a = _write_scene(tmp_path / "a.toml", 'volume = "phantom:sphere:24"\nsize = [20, 20]\n')
    b = _write_scene(tmp_path / "b.json", '{"volume": "phantom:torus:24", "size": [20, 20], "mode": "mip"}')
    (tmp_path / "par").mkdir()
    (tmp_path / "ser").mkdir()
    argv = ["batch", a, b, "--sweep", "step=0.5;1", "--no-progress"]
    assert cli.main(argv + ["-o", "ser/{scene}_{frame}.png"]) == 0
    assert cli.main(argv + ["--workers", "2", "-o", "par/{scene}_{frame}.png"]) == 0
    assert "2 local workers" in capsys.readouterr().out
    names = sorted(p.name for p in (tmp_path / "par").iterdir())
    assert names == ["a_0.png", "a_1.png", "b_0.png", "b_1.png"]
    for n in names:
        assert (tmp_path / "par" / n).read_bytes() == (tmp_path / "ser" / n).read_bytes()
    assert (tmp_path / "par" / "a_0.png").read_bytes() != (tmp_path / "par" / "a_1.png").read_bytes()


def test_batch_camera_path_frames_equal_vkvol_render(tmp_path, monkeypatch):
    """``--camera-path FILE.json``: frame k is the scene with frame k's keys over it; a frame
    with camera_pos replaces the scene's orbit (as the flag does): the same bytes as
    ``vkvol render --scene`` with those flags."""
    monkeypatch.chdir(tmp_path)
    scene = _write_scene(tmp_path / "s.toml", 'volume = "phantom:sphere:24"\nsize = [20, 16]\nazimuth = 30\n')
    (tmp_path / "path.json").write_text('[{"elevation": -10}, {"zoom": 2.5}, {"camera_pos": [90, -20, 30]}]')
    assert cli.main(["batch", scene, "--camera-path", "path.json", "-o", "b_{frame}.png"]) == 0
    for k, flags in enumerate((["--elevation", "-10"], ["--zoom", "2.5"], ["--camera-pos", "90,-20,30"])):
        assert cli.main(["render", "--scene", scene, *flags, "-o", f"r_{k}.png"]) == 0
        assert (tmp_path / f"b_{k}.png").read_bytes() == (tmp_path / f"r_{k}.png").read_bytes()


def test_batch_on_a_running_scheduler(client, tmp_path, monkeypatch, capsys):
    """``--scheduler ADDRESS`` renders on an existing cluster (the fixture's) and leaves it
    running: the same bytes as the serial batch."""
    monkeypatch.chdir(tmp_path)
    scene = _write_scene(tmp_path / "s.toml", 'volume = "phantom:sphere:24"\nsize = [20, 20]\n')
    assert cli.main(["batch", scene, "--turntable", "2", "-o", "ser_{frame}.png"]) == 0
    address = client.scheduler.address
    assert cli.main(["batch", scene, "--turntable", "2", "--scheduler", address, "-o", "par_{frame}.png"]) == 0
    assert address in capsys.readouterr().out
    for k in range(2):
        assert (tmp_path / f"par_{k}.png").read_bytes() == (tmp_path / f"ser_{k}.png").read_bytes()
    assert len(vd.worker_stats(client)) == 2  # still there


@pytest.mark.parametrize("extra, words", [
    (["--workers", "0"], "--workers"),
    (["--sweep", "nosuchkey=1;2"], "--sweep"),
    (["--sweep", "step=0.5;fast"], "--sweep step"),
    (["--turntable", "3", "-o", "same.png"], "writes same.png for two frames"),
    (["-o", "{nope}.png"], "output pattern"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "not allowed with"),
    (["--scheduler", "nonsense"], "cannot reach the Dask scheduler"),
    (["--camera-path", "missing.json"], "camera path missing.json"),
    (["--camera-path", "s.toml"], "not JSON"),
    (["--camera-path", "s.toml", "--turntable", "2"], "either --turntable or --camera-path"),
])
def test_batch_bad_input_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch, extra, words):
    scene = _write_scene(tmp_path / "s.toml", 'volume = "phantom:sphere:8"\nsize = [8, 8]\n')
    monkeypatch.chdir(tmp_path)
    try:
        code = cli.main(["batch", scene, *extra])
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_render_many_checks_scenes_before_rendering():
    with pytest.raises(VkvolError, match="unknown key 'stepp'"):
        vd.render_many(None, [dict(volume="phantom:sphere:8", stepp=1)])
    with pytest.raises(VkvolError, match="size"):
        vd.render_many(None, [dict(volume="phantom:sphere:8", size=[0, 8])])
    with pytest.raises(VkvolError, match="2 scenes but 1 outputs"):
        vd.render_many(None, SCENES[:2], ["a.png"])


# -- data-parallel, sort-last (render_chunked) -----------------------------------------------

def _single_machine(array, scene):
    """The peer: the whole array rendered as one Volume on one Renderer, same scene, ert=1."""
    import vkvol
    from vkvol.config.arguments import make_camera, render_settings
    from vkvol.distributed.jobs import normalize, scene_args
    args = scene_args(normalize(dict(scene, ert=1.0)))
    volume = vkvol.Volume(array, spacing=args.spacing or (1.0, 1.0, 1.0), origin=args.origin or (0.0, 0.0, 0.0))
    with vkvol.Renderer() as r:
        return r.render(volume, make_camera(args, volume), render_settings(args, volume)).rgba


@pytest.mark.parametrize("scene", [
    dict(size=[40, 32], azimuth=30.0, elevation=25.0),
    dict(size=[32, 32], mode="mip", tf="grayscale", azimuth=200.0, spacing=[1.0, 1.5, 0.75]),
    pytest.param(dict(size=[36, 28], gradient="central4", azimuth=-70.0, elevation=-40.0, origin=[5.0, -2.0, 1.0]),
                 marks=pytest.mark.slow),
], ids=["dvr", "mip-anisotropic", "dvr-central4-below"])
def test_render_chunked_equals_the_single_machine_image(client, scene):
    """A 36 x 32 x 28 Marschner-Lobb array in 2 x 2 x 2 dask chunks, persisted on the 2 workers:
    each chunk rendered (with ghost voxels) on a worker, the segments composited front to back on
    the client, equal to the one-Volume render (ert=1) to 1e-4; both workers took chunks."""
    import dask.array as da

    import vkvol
    array = np.asarray(vkvol.phantom("marschner-lobb", 36).data)[:28, :32, :36]
    data = client.persist(da.from_array(array, chunks=(14, 16, 18)))
    result = vd.render_chunked(client, data, scene)
    want = _single_machine(array, scene)
    assert result.rgba.shape == want.shape and want[..., 3].max() > 0.3
    np.testing.assert_allclose(result.rgba, want, atol=1e-4, rtol=0)
    workers = result.metadata["vkvol:workers"].split(",")
    assert len(workers) == 8 and len(set(workers)) == 2


def test_render_chunked_turntable_in_one_graph(client):
    """A list of scenes (a turntable) renders in one graph: each frame equals the one-Volume
    render of its scene to 1e-4."""
    import dask.array as da

    import vkvol
    array = np.asarray(vkvol.phantom("sphere", 24).data)
    data = client.persist(da.from_array(array, chunks=(12, 12, 24)))
    scenes = vd.turntable(dict(size=[24, 24], elevation=10.0), 3)
    results = vd.render_chunked(client, data, scenes, register_plugin=False)
    assert len(results) == 3
    for got, scene in zip(results, scenes):
        np.testing.assert_allclose(got.rgba, _single_machine(array, scene), atol=1e-4, rtol=0)
    assert not np.array_equal(results[0].rgba, results[1].rgba)


def test_render_chunked_refuses_in_one_line(client):
    import dask.array as da
    data = da.zeros((16, 16, 16), dtype=np.uint8, chunks=(8, 8, 2))
    for scene, words in ((dict(size=[8, 8]), "narrower than the"),
                         (dict(size=[8, 8], volume="phantom:sphere:8"), "drop the scene's volume"),
                         (dict(size=[8, 8], shadows="rays"), "without shadows"),
                         (dict(size=[8, 8], auto=True), "not auto")):
        chunks = (8, 8, 2) if "narrower" in words else (8, 8, 8)
        with pytest.raises(VkvolError, match=words):
            vd.render_chunked(client, data.rechunk(chunks), scene, register_plugin=False)
    with pytest.raises(VkvolError, match="3D dask array"):
        vd.render_chunked(client, np.zeros((4, 4, 4)), {})


def test_slabs_are_read_in_the_task_thread_on_a_worker(client):
    """Inside a worker's task a dask slab is computed synchronously (a nested compute on the
    cluster waits for a worker thread that every rendering task holds: issue 25's batch hang);
    on the client the default scheduler stays."""
    from vkvol.util.slabs import dask_scheduler, read_slab
    da = pytest.importorskip("dask.array")
    assert dask_scheduler() is None
    assert client.submit(dask_scheduler, pure=False).result(timeout=60) == "synchronous"
    data = da.arange(4 * 3 * 2, chunks=6).reshape(4, 3, 2)
    got = client.submit(read_slab, data, 1, 3, pure=False).result(timeout=60)
    np.testing.assert_array_equal(got, np.arange(24).reshape(4, 3, 2)[1:3])


def _omezarr(path, levels: int = 2):
    zarr = pytest.importorskip("zarr")
    pytest.importorskip("ome_zarr")
    from ome_zarr.io import parse_url
    from ome_zarr.scale import Scaler
    from ome_zarr.writer import write_image
    z, y, x = np.mgrid[:48, :48, :48]
    data = (255 * np.exp(-((x - 24) ** 2 + (y - 24) ** 2 + (z - 24) ** 2) / 200.0)).astype(np.uint8)
    write_image(data, zarr.group(store=parse_url(str(path), mode="w").store), axes="zyx",
                scaler=Scaler(max_layer=levels - 1))
    return path


@pytest.mark.slow
def test_batch_of_an_omezarr_on_two_workers_finishes_and_equals_serial(tmp_path):
    """issue 25: ``vkvol batch SCENE --turntable 4 --workers 2`` on a 2-level OME-Zarr hung as
    soon as a worker rendered its second frame. Run as a child with a time limit, so a hang
    fails the test instead of the suite; the frames equal a serial batch's bytes."""
    import subprocess
    import sys
    _omezarr(tmp_path / "vol.zarr")
    (tmp_path / "s.toml").write_text('volume = "vol.zarr"\nsize = [24, 24]\n')
    run = [sys.executable, "-m", "vkvol", "batch", "s.toml", "--turntable", "4"]
    serial = subprocess.run([*run, "-o", "ser_{frame}.png"], cwd=tmp_path, capture_output=True, text=True, timeout=240)
    assert serial.returncode == 0, serial.stderr
    par = subprocess.run([*run, "--workers", "2", "-o", "par_{frame}.png"], cwd=tmp_path, capture_output=True,
                         text=True, timeout=240)
    assert par.returncode == 0, par.stderr
    for k in range(4):
        assert (tmp_path / f"par_{k}.png").read_bytes() == (tmp_path / f"ser_{k}.png").read_bytes()
