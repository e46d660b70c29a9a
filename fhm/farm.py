"""Render farms: animation frames as tasks on a Dask (dask.distributed) cluster.

``render_frames(path, frames, pattern)`` renders each frame of an animation file (or of a static
groom/strands file) as one task. Work ships as the file path plus parameters - every worker
reads the USD file itself (once per process) - and every worker writes its frame atomically
(temp file + rename), so a task that is retried after a worker dies, or runs twice, leaves one
complete file per frame, never a half-written one; the temp files of killed workers are removed once
all frames are done. Frames whose file already exists are skipped
unless ``overwrite``.

Clusters: ``scheduler="tcp://host:port"`` uses a running scheduler (``dask-scheduler`` plus
``dask-worker`` processes, see the README); otherwise a ``LocalCluster`` of ``workers`` processes
(one thread each: the numba kernels use the threads of their process) is started for the call.
"""

from __future__ import annotations

import functools
import os
import re
from collections.abc import Callable, Iterable
from pathlib import Path

from ._files import remove_orphans
from .errors import FhmError

FRAME_TOKEN = re.compile(r"#+")


def parse_frames(text: str) -> list[float]:
    """``"1-240"``, ``"1,5,10-20"`` or ``"12"`` -> the frame numbers, in order, without repeats."""
    frames: list[float] = []
    for part in str(text).split(","):
        part = part.strip()
        m = re.fullmatch(r"(-?\d+)(?:-(-?\d+))?", part)
        if not m:
            raise FhmError(f"--frames takes numbers and ranges like 1-240 or 1,5,10-20, got {text!r}")
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) is not None else lo
        if hi < lo:
            raise FhmError(f"--frames range {part!r} runs backwards")
        if hi - lo > 1_000_000:
            raise FhmError(f"--frames range {part!r} is absurdly long")
        frames += [float(f) for f in range(lo, hi + 1) if float(f) not in frames]
    return frames


def frame_path(pattern: str | os.PathLike, frame: float) -> Path:
    """``frames/hair.####.png`` with frame 7 -> ``frames/hair.0007.png`` (the run of # sets the padding)."""
    pattern = str(pattern)
    tokens = FRAME_TOKEN.findall(pattern)
    if len(tokens) != 1:
        raise FhmError(f"the output pattern needs exactly one run of # for the frame number, got {pattern!r}")
    width = len(tokens[0])
    return Path(FRAME_TOKEN.sub(f"{int(frame):0{width}d}", pattern))


@functools.lru_cache(maxsize=4)
def _load(path: str, mtime_ns: int):
    from . import io

    return io.load(path)


def _render(path: str, frame: float | None, options, tile: tuple | None = None):
    """Render ``frame`` of the file at ``path`` (read once per process) with ``options``
    (:class:`fhm.render.RenderOptions`); ``tile`` (x0, y0, w, h) renders that tile of the image.

    The camera is chosen on the whole file's object (an animation's rest pose), so every frame
    and every tile of a run gets the same view.
    """
    from .model import Animation

    obj = _load(str(path), os.stat(path).st_mtime_ns)
    camera = options.camera_for(obj)
    if tile is not None:
        camera = camera.tile(*tile)
    if isinstance(obj, Animation):
        obj = obj.frame(0) if frame is None else obj.frame_at_time(frame)
    return options.render(obj, camera)


def _options(options):
    from .render.options import RenderOptions

    return RenderOptions.coerce(options)


def render_frame(path: str, frame: float | None, out: str, options) -> str:
    """Render one frame of ``path`` to ``out`` (the task a worker runs); returns ``out``.

    ``options``: :class:`fhm.render.RenderOptions`, or a dict of its fields.
    """
    from .render import write_image

    write_image(_render(path, frame, _options(options)), out)
    return out


def render_frames(path: str | os.PathLike, frames: Iterable[float], pattern: str | os.PathLike, *,
                  workers: int | None = None, scheduler: str | None = None, overwrite: bool = False,
                  retries: int = 3, progress: Callable[[int, int], None] | None = None,
                  options=None, **fields) -> list[Path]:
    """Render ``frames`` of ``path`` to files named by ``pattern`` on a Dask cluster.

    Parameters
    ----------
    path : an animation (or groom/strands) file every worker can read at the same path
    frames : time codes to render
    pattern : output path with one run of ``#`` for the zero-padded frame number
    workers : processes of the LocalCluster started when there is no ``scheduler`` (default: cores)
    scheduler : address of a running dask scheduler (``tcp://host:port``)
    overwrite : render frames whose file already exists (default: skip them)
    retries : how often Dask retries a failed frame
    progress : called with (done, total) as frames finish
    options : :class:`fhm.render.RenderOptions` (or a dict of its fields); ``fields`` given as
        keywords (size=, camera=, aa=, space=, guides_only=, translate_axis=, shading=) change it

    Returns the paths of all requested frames (rendered now or already there).
    """
    from distributed import Client, LocalCluster, as_completed

    options = _options(options).with_(**fields) if fields else _options(options)
    path = str(Path(path).resolve())
    if not os.path.isfile(path):
        raise FhmError("no such file", file=path)
    frames = list(frames)
    outs = [frame_path(pattern, f).resolve() for f in frames]
    if len(set(outs)) != len(outs):
        raise FhmError(f"the pattern {str(pattern)!r} gives two frames the same file name")
    for o in {o.parent for o in outs}:
        o.mkdir(parents=True, exist_ok=True)
    todo = [(f, o) for f, o in zip(frames, outs) if overwrite or not o.exists()]
    if progress:
        progress(len(frames) - len(todo), len(frames))
    if not todo:
        return outs
    cluster = None
    if scheduler is None:
        n = workers or os.cpu_count() or 1
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None)
    try:
        with Client(scheduler or cluster) as client:
            futures = [client.submit(render_frame, path, f, str(o), options, key=f"fhm-frame-{o.name}-{f:g}",
                                     retries=retries, pure=False) for f, o in todo]
            done = len(frames) - len(todo)
            for future in as_completed(futures):
                future.result()  # re-raises a frame's error here, with its message
                done += 1
                if progress:
                    progress(done, len(frames))
    finally:
        if cluster is not None:
            cluster.close()
    for _, o in todo:  # a worker killed mid-write leaves its temp file; every frame is complete now
        remove_orphans(o)
    return outs


def map_tasks(fn: Callable, args: list[tuple], *, scheduler: str | None = None, workers: int | None = None,
              retries: int = 3) -> list:
    """``[fn(*a) for a in args]``, as Dask tasks when a ``scheduler`` address or ``workers`` is given.

    Without either, the calls run here, one after the other. Results come back in the order of
    ``args``; a task's error is raised here.
    """
    if scheduler is None and workers is None:
        return [fn(*a) for a in args]
    from distributed import Client, LocalCluster

    cluster = None if scheduler else LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                                 dashboard_address=None)
    try:
        with Client(scheduler or cluster) as client:
            futures = [client.submit(fn, *a, retries=retries, pure=False) for a in args]
            return client.gather(futures)
    finally:
        if cluster is not None:
            cluster.close()


def render_tile(path: str, frame: float | None, x0: int, y0: int, w: int, h: int, options):
    """The (h, w, 4) float32 tile at (x0, y0) of the ``options.size``-square render of ``path`` (a task)."""
    return _render(path, frame, _options(options), (x0, y0, w, h))


def render_tiled(path: str | os.PathLike, out: str | os.PathLike, *, tiles: int, frame: float | None = None,
                 workers: int | None = None, scheduler: str | None = None, options=None, **fields) -> Path:
    """One huge frame as ``tiles`` x ``tiles`` Dask tasks, stitched and written atomically to ``out``.

    Each tile is rendered with :meth:`fhm.camera.Camera.tile` of the full view, so the stitched image
    is the full render (screen-space branches are made in the full image's pixel frame).
    ``options`` and ``fields`` as for :func:`render_frames` (``size`` is the full image's).
    """
    import numpy as np

    from .render import write_image

    options = _options(options).with_(**fields) if fields else _options(options)
    size = options.size
    path = str(Path(path).resolve())
    if not os.path.isfile(path):
        raise FhmError("no such file", file=path)
    if not 1 <= tiles <= min(size, 64):
        raise FhmError(f"--tiles must be in [1, {min(size, 64)}], got {tiles}")
    edges = [round(i * size / tiles) for i in range(tiles + 1)]
    jobs = [(path, frame, edges[i], edges[j], edges[i + 1] - edges[i], edges[j + 1] - edges[j], options)
            for j in range(tiles) for i in range(tiles)]
    parts = map_tasks(render_tile, jobs, scheduler=scheduler, workers=workers)
    img = np.empty((size, size, 4), np.float32)
    for (_, _, x0, y0, w, h, _), part in zip(jobs, parts):
        img[y0:y0 + h, x0:x0 + w] = part
    return write_image(img, out)
