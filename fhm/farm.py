"""Render farms: animation frames as tasks on a Dask (dask.distributed) cluster.

``render_frames(path, frames, pattern)`` renders each frame of an animation file (or of a static
groom/strands file) as one task. Work ships as the file path plus parameters - every worker
reads the USD file itself (once per process) - and every worker writes its frame atomically
(temp file + rename, every write checked), so a task that is rerun after a worker dies, or runs
twice, leaves one complete file per frame, never a half-written one; the temp files of killed workers
are removed once all frames are done. A frame whose file is already a complete image (a regular,
non-empty file that OpenImageIO opens and reads to its last scanline) is skipped unless
``overwrite``; a truncated, empty or corrupt one is rendered again.

Errors: the outputs are checked before any task is submitted (a directory where a frame goes, an
unsupported suffix, a directory that cannot be made). A task's error is an :class:`FhmError` and is
permanent: it is not retried, the run stops and the error is raised here, with its message. Only a
worker that dies (killed, out of memory) gets its frame rerun elsewhere, by the scheduler
(``distributed.scheduler.allowed-failures``, 3 by default); a frame that kills its worker every time
raises an FhmError too. Dask's own log lines are silenced for the run (``silence_logs`` on the
LocalCluster, distributed's loggers at CRITICAL here), so a failing run says one thing: fhm's error.

Clusters: ``scheduler="tcp://host:port"`` uses a running scheduler (``dask-scheduler`` plus
``dask-worker`` processes, see the README); otherwise a ``LocalCluster`` of ``workers`` processes
(one thread each: the numba kernels use the threads of their process) is started for the call.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import os
import re
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from ._files import remove_orphans
from ._signals import held_sigint
from .errors import FhmError

FRAME_TOKEN = re.compile(r"#+")


def parse_frames(text: str, *, limit: int = 1_000_000) -> list[float]:
    """``"1-240"``, ``"1,5,10-20"`` or ``"12"`` -> the frame numbers, in order, without repeats.

    Linear in the frames asked for, which are capped at ``limit`` (ranges are counted, repeats
    included, before any is expanded): more is an FhmError saying so.
    """
    text = str(text)
    shown = text if len(text) <= 60 else text[:57] + "..."
    parts = []
    requested = 0
    for part in text.split(","):
        part = part.strip()
        m = re.fullmatch(r"(-?[0-9]{1,9})(?:-(-?[0-9]{1,9}))?", part)
        if not m:
            raise FhmError(f"--frames takes numbers and ranges like 1-240 or 1,5,10-20, got {shown!r}")
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) is not None else lo
        if hi < lo:
            raise FhmError(f"--frames range {part!r} runs backwards: write it low-high, like {hi}-{lo}")
        requested += hi - lo + 1
        if requested > limit:
            raise FhmError(f"--frames {shown!r} asks for more than {limit:,} frames, the most one run renders: "
                           "split it into several runs")
        parts.append((lo, hi))
    frames: list[float] = []
    seen: set[int] = set()
    for lo, hi in parts:
        for f in range(lo, hi + 1):
            if f not in seen:
                seen.add(f)
                frames.append(float(f))
    return frames


def frame_path(pattern: str | os.PathLike, frame: float) -> Path:
    """``frames/hair.####.png`` with frame 7 -> ``frames/hair.0007.png`` (the run of # sets the padding)."""
    import math

    pattern = str(pattern)
    tokens = FRAME_TOKEN.findall(pattern)
    if len(tokens) != 1:
        raise FhmError(f"the output pattern needs exactly one run of # for the frame number, got {pattern!r}")
    width = len(tokens[0])
    if width > 16:
        raise FhmError(f"the output pattern's run of # pads frame numbers to {width} digits: use at most 16, "
                       f"got {pattern!r}")
    try:
        finite = not isinstance(frame, (bool, str)) and math.isfinite(float(frame)) and abs(float(frame)) < 1e15
    except (TypeError, ValueError, OverflowError):
        finite = False
    if not finite:
        raise FhmError(f"a frame number must be a finite number below 10^15, got {frame!r}")
    return Path(FRAME_TOKEN.sub(f"{int(frame):0{width}d}", pattern))


@functools.lru_cache(maxsize=4)
def _load(path: str, mtime_ns: int):
    from . import io

    return io.load(path)


def _render(path: str, frame: float | None, options, tile: tuple | None = None):
    """Render ``frame`` of the file at ``path`` (read once per process) with ``options``
    (:class:`fhm.render.RenderOptions`); ``tile`` (x0, y0, w, h) renders that tile of the image.

    The camera is chosen on the whole file's object (an animation's rest pose), so every frame
    and every tile of a run gets the same view (:meth:`fhm.render.RenderOptions.image`, as one image).
    """
    return options.image(_load(str(path), os.stat(path).st_mtime_ns), frame, tile)


def _options(options):
    from .render.options import RenderOptions

    return RenderOptions.coerce(options)


@contextmanager
def _as_fhm_error(file: str | None) -> Iterator[None]:
    """Inside a task: an OSError or MemoryError becomes an :class:`FhmError` naming ``file``, so that
    every error a task raises is a permanent one with a message (FhmErrors pass as they are)."""
    try:
        yield
    except FhmError as exc:
        exc.__cause__ = exc.__context__ = None  # Dask pickles the chain: a pxr or OIIO error in it would not
        raise
    except MemoryError:
        raise FhmError("out of memory on the worker: try a smaller --size or fewer workers per machine",
                       file=file) from None
    except OSError as exc:
        raise FhmError(f"{exc.strerror or exc}", file=exc.filename or file) from None


def render_frame(path: str, frame: float | None, out: str, options) -> str:
    """Render one frame of ``path`` to ``out`` (the task a worker runs); returns ``out``.

    ``options``: :class:`fhm.render.RenderOptions`, or a dict of its fields. Every error is an
    :class:`FhmError` (see :func:`render_frames`).
    """
    from .render import write_image

    with _as_fhm_error(out):
        write_image(_render(path, frame, _options(options)), out)
    return out


def frame_problem(out: str | os.PathLike) -> str | None:
    """Why the frame file ``out`` is not done (None when it is a complete image): see
    :func:`fhm.render.image.image_problem`."""
    from .render.image import image_problem

    return image_problem(out)


_DASK_LOGGERS = ("distributed", "tornado")


@contextmanager
def _quiet_dask() -> Iterator[None]:
    """Dask's loggers in this process at CRITICAL while a run lasts (restored after): a task's error
    is fhm's to report, once, not Dask's as a traceback per attempt."""
    names = {n for n in logging.root.manager.loggerDict
             if any(n == p or n.startswith(p + ".") for p in _DASK_LOGGERS)} | set(_DASK_LOGGERS)
    saved = {n: logging.getLogger(n).level for n in names}
    for n in names:
        logging.getLogger(n).setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for n, level in saved.items():
            logging.getLogger(n).setLevel(level)


def _local_cluster(n: int):
    from distributed import LocalCluster

    # no dashboard; the scheduler's HTTP server (health, metrics) on a free local port, so a busy 8787
    # (another cluster) does not make Dask warn
    return LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                        scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
                        silence_logs=logging.CRITICAL)


@contextmanager
def _client(scheduler: str | None, workers: int | None) -> Iterator:
    """A dask Client of the running ``scheduler``, or of a LocalCluster of ``workers`` processes
    (closed on exit); Dask's logging is quiet meanwhile.

    Ctrl-C is held while the cluster and the client start (a LocalCluster interrupted then cannot be
    closed, and Dask's exit handler prints its traceback). Interrupted while tasks run, the client and
    the cluster are closed with Dask's and asyncio's complaints silenced for good (the gathers the
    interrupt cut short are only garbage-collected later, and asyncio logs each one as a traceback):
    Ctrl-C ends in fhm's one ``interrupted`` line."""
    from distributed import Client

    with _quiet_dask():
        cluster = client = None
        try:
            with held_sigint():
                if scheduler is None:
                    cluster = _local_cluster(workers or os.cpu_count() or 1)
                try:
                    client = Client(scheduler or cluster)
                except OSError as exc:  # no scheduler there (distributed raises OSError on a timeout)
                    raise FhmError(f"cannot reach the dask scheduler {scheduler}: {exc}; start it (dask-scheduler) "
                                   "or check the address") from None
            yield client
        except KeyboardInterrupt:
            _silence_for_good()
            with held_sigint(), contextlib.suppress(Exception):
                _close(client, cluster)
            client = cluster = None
            raise
        finally:
            _close(client, cluster)


def _close(client, cluster) -> None:
    if client is not None:
        client.close()
    if cluster is not None:
        cluster.close()


def _silence_for_good() -> None:
    """Dask's and asyncio's loggers at CRITICAL from now on (the run was interrupted)."""
    for name in (*_DASK_LOGGERS, "asyncio"):
        logging.getLogger(name).setLevel(logging.CRITICAL)
        logging.getLogger(name).disabled = True


def _task_error(exc: BaseException, file: str | None = None, what: str = "the task") -> FhmError | None:
    """The FhmError to raise for a task's exception: its own, or one for a worker that kept dying
    (None: not a task error fhm knows, let it through)."""
    from distributed import KilledWorker

    if isinstance(exc, FhmError):
        return exc
    if isinstance(exc, KilledWorker):
        return FhmError(f"the workers running {what} died every time it was tried (out of memory? try a smaller "
                        "--size or fewer workers per machine)", file=file)
    return None


def _check_outputs(outs: list[Path]) -> None:
    """Raise an FhmError for an output that cannot be written, before any task is submitted."""
    from .render.image import check_output

    for d in sorted({o.parent for o in outs}):
        try:
            d.mkdir(parents=True, exist_ok=True)
        except (FileExistsError, NotADirectoryError):
            raise FhmError("a file is in the way of the output directory: choose another -o pattern",
                           file=str(d)) from None
        except OSError as exc:
            raise FhmError(f"cannot make the output directory: {exc.strerror or exc}", file=str(d)) from None
        if not os.access(d, os.W_OK | os.X_OK):
            raise FhmError("the output directory is not writable", file=str(d))
    for o in outs:
        if o.is_dir():
            raise FhmError("is a directory where a frame's image goes: remove it or choose another -o pattern",
                           file=str(o))
        check_output(o)


def render_frames(path: str | os.PathLike, frames: Iterable[float], pattern: str | os.PathLike, *,
                  workers: int | None = None, scheduler: str | None = None, overwrite: bool = False,
                  retries: int = 0, progress: Callable[[int, int], None] | None = None,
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
    retries : how often Dask reruns a frame whose task raised (default 0: fhm's errors are permanent;
        a worker that dies is a separate matter, rerun by the scheduler's ``allowed-failures``)
    progress : called with (done, total) as frames finish
    options : :class:`fhm.render.RenderOptions` (or a dict of its fields); ``fields`` given as
        keywords (size=, camera=, aa=, space=, guides_only=, translate_axis=, shading=, line_width=) change it

    Returns the paths of all requested frames (rendered now or already there). Raises
    :class:`FhmError` for an output that cannot be written (before any task runs) and for the first
    frame that fails (the run stops there; frames already written stay, complete).
    """
    from distributed import as_completed

    options = _options(options).with_(**fields) if fields else _options(options)
    path = str(Path(path).resolve())
    if not os.path.isfile(path):
        raise FhmError("no such file", file=path)
    frames = list(frames)
    outs = [frame_path(pattern, f).resolve() for f in frames]
    if len(set(outs)) != len(outs):
        raise FhmError(f"the pattern {str(pattern)!r} gives two frames the same file name")
    _check_outputs(outs)
    todo = [(f, o) for f, o in zip(frames, outs) if overwrite or frame_problem(o) is not None]
    if progress:
        progress(len(frames) - len(todo), len(frames))
    if not todo:
        return outs
    complete = False
    try:
        with _client(scheduler, workers) as client:
            futures = {client.submit(render_frame, path, f, str(o), options, key=f"fhm-frame-{o.name}-{f:g}",
                                     retries=retries, pure=False): (f, o) for f, o in todo}
            done = len(frames) - len(todo)
            for future in as_completed(futures):
                try:
                    future.result()  # re-raises a frame's error here, with its message
                except Exception as exc:
                    f, o = futures[future]
                    error = _task_error(exc, str(o), f"frame {f:g}")
                    if error is None:
                        raise
                    raise error from None
                done += 1
                if progress:
                    progress(done, len(frames))
            complete = True
    finally:
        if complete or scheduler is None:  # every writer is done (or, local, stopped with its cluster)
            for _, o in todo:  # a worker killed mid-write leaves its temp file
                remove_orphans(o)
    return outs


def map_tasks(fn: Callable, args: list[tuple], *, scheduler: str | None = None, workers: int | None = None,
              retries: int = 0) -> list:
    """``[fn(*a) for a in args]``, as Dask tasks when a ``scheduler`` address or ``workers`` is given.

    Without either, the calls run here, one after the other. Results come back in the order of
    ``args``; a task's error is raised here (not retried unless ``retries``; a worker that dies is
    rerun by the scheduler, and one that dies every time gives an FhmError). Dask's logging is quiet.
    """
    if scheduler is None and workers is None:
        return [fn(*a) for a in args]
    with _client(scheduler, workers) as client:
        futures = [client.submit(fn, *a, retries=retries, pure=False) for a in args]
        try:
            return client.gather(futures)
        except Exception as exc:
            error = _task_error(exc, what=getattr(fn, "__name__", "a task"))
            if error is None:
                raise
            raise error from None


RASTER_TILE = 64
"""The renderer's screen tiles, in pixels (``fhm.render._kernels.TILE``; not imported here, which
would load numba): :func:`tile_edges` puts the edges of ``--tiles`` on them, so that no screen tile
is drawn twice (a ``--tiles`` tile is drawn as the screen tiles that hold it, then cut out of them:
:meth:`fhm.render.RenderOptions.image`)."""


def tile_edges(size: int, tiles: int) -> list[int]:
    """The ``tiles + 1`` pixel edges splitting ``size`` into ``tiles`` nearly equal runs, each inner
    edge on a multiple of :data:`RASTER_TILE` when every run can be that long (``size // tiles >=
    RASTER_TILE``). Any edges give the untiled image bit for bit (a tile is drawn as the renderer's
    screen tiles that hold it, then cut out); on these, no screen tile is drawn by two tiles.

    >>> tile_edges(1000, 6)
    [0, 192, 320, 512, 640, 832, 1000]
    >>> tile_edges(64, 4)
    [0, 16, 32, 48, 64]
    """
    if size // tiles >= RASTER_TILE:  # runs >= 64 px: rounding to multiples of 64 keeps them increasing
        inner = [RASTER_TILE * round(i * size / tiles / RASTER_TILE) for i in range(1, tiles)]
    else:
        inner = [round(i * size / tiles) for i in range(1, tiles)]
    return [0, *inner, size]


def render_tile(path: str, frame: float | None, x0: int, y0: int, w: int, h: int, options):
    """The (h, w, 4) float32 tile at (x0, y0) of the ``options.size``-square render of ``path`` (a task)."""
    with _as_fhm_error(path):
        return _render(path, frame, _options(options), (x0, y0, w, h))


def render_tiled(path: str | os.PathLike, out: str | os.PathLike, *, tiles: int, frame: float | None = None,
                 workers: int | None = None, scheduler: str | None = None, options=None, **fields) -> Path:
    """One huge frame as ``tiles`` x ``tiles`` Dask tasks, stitched and written atomically to ``out``.

    Each tile is rendered with :meth:`fhm.camera.Camera.tile` of the full view, so the stitched image
    is the full render bit for bit (screen-space branches are made in the full image's pixel frame):
    each tile is drawn as the renderer's screen tiles that hold it, so it composites the same
    segments in the same order as the untiled render, and projects in the full image's pixel frame,
    moved by its whole-pixel origin (:meth:`fhm.render.RenderOptions.image`). Its edges lie on those
    screen tiles where the tiles are large enough (:func:`tile_edges`), so no screen tile is drawn twice.
    ``options`` and ``fields`` as for :func:`render_frames` (``size`` is the full image's).
    """
    import numpy as np

    from .render import write_image
    from .render.image import check_output

    options = _options(options).with_(**fields) if fields else _options(options)
    size = options.size
    path = str(Path(path).resolve())
    if not os.path.isfile(path):
        raise FhmError("no such file", file=path)
    check_output(out)  # before the tiles are rendered: a bad output name fails now, not after the work
    if not 1 <= tiles <= min(size, 64):
        raise FhmError(f"--tiles must be in [1, {min(size, 64)}], got {tiles}")
    edges = tile_edges(size, tiles)
    jobs = [(path, frame, edges[i], edges[j], edges[i + 1] - edges[i], edges[j + 1] - edges[j], options)
            for j in range(tiles) for i in range(tiles)]
    parts = map_tasks(render_tile, jobs, scheduler=scheduler, workers=workers)
    img = np.empty((size, size, 4), np.float32)
    for (_, _, x0, y0, w, h, _), part in zip(jobs, parts):
        img[y0:y0 + h, x0:x0 + w] = part
    return write_image(img, out)
