"""Outputs that cannot silently break (the hardening issue): every image write is checked (a full disk
keeps the old file and says so in one line), OpenImageIO failures always give a reason, the bytes are
reproducible, a farm frame is done only when it is a complete image, permanent task errors are not
retried (and Dask stays quiet), and tiles are the untiled render bit for bit."""

import os
import resource
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import distributed  # noqa: F401 - imported before any CLI run: see the note in the report on dask.config.set
import numpy as np
import pytest

import fhm
from fhm import farm
from fhm.cli import main
from fhm.errors import FhmError, FileFormatError
from fhm.render.image import image_problem, read_image, write_image

ROOT = Path(__file__).resolve().parents[1]
LIMIT = 8 * 1024  # bytes a child process may write to one file: less than any render below


@pytest.fixture(scope="module")
def groom_file(tmp_path_factory):
    return fhm.io.save(fhm.generate.paper(seed=0), tmp_path_factory.mktemp("groom") / "paper.usdc")


@pytest.fixture(scope="module")
def small_file(tmp_path_factory):
    return fhm.io.save(fhm.generate.fig1("f"), tmp_path_factory.mktemp("small") / "fig1f.usda")


def _image(seed=0, size=24):
    img = np.random.default_rng(seed).random((size, size, 4)).astype(np.float32)
    img[..., :3] *= img[..., 3:]  # premultiplied
    return img


def _limited():
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit returns EFBIG, no signal kills us
    resource.setrlimit(resource.RLIMIT_FSIZE, (LIMIT, LIMIT))


def _run_limited(argv):
    """``fhm.cli.main(argv)`` in a child process that may write at most LIMIT bytes to a file."""
    code = textwrap.dedent(f"""
        import signal, sys
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        from fhm.cli import main
        sys.exit(main({[str(a) for a in argv]!r}))
    """)
    return subprocess.run([sys.executable, "-c", code], preexec_fn=_limited, capture_output=True, text=True,
                          cwd=ROOT, timeout=600)


# -- 1. a full disk never replaces a good image with a broken one --------------------------------------
@pytest.mark.parametrize("suffix", [".png", ".exr", ".tif"])
def test_a_full_disk_keeps_the_old_image_and_says_so_in_one_line(groom_file, tmp_path, suffix):
    out = tmp_path / f"r{suffix}"
    assert main(["-q", "render", str(groom_file), "-o", str(out), "--size", "128"]) == 0  # a good old file
    old = out.read_bytes()  # (and the kernels are compiled and cached: the child writes no cache files)
    done = _run_limited(["render", groom_file, "-o", out, "--size", "256"])
    assert done.returncode == 2, done.stdout + done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {out}: cannot write the image (disk full?): "), lines
    assert lines[0].endswith("the old file is kept"), lines
    assert "Traceback" not in done.stderr and "wrote" not in done.stdout
    reason = lines[0].split("(disk full?): ", 1)[1]
    assert reason.strip(" ;") and not reason.startswith(";")  # OpenImageIO's reason, never empty
    assert out.read_bytes() == old
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]  # no temp file left


def test_frames_on_a_full_disk_fail_once_and_a_rerun_renders_them(small_file, tmp_path):
    pattern = tmp_path / "f" / "h.#.exr"
    done = _run_limited(["render", small_file, "--frames", "0-1", "-o", pattern, "--size", "128", "--workers", "1"])
    assert done.returncode == 2, done.stdout + done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot write the image (disk full?)" in lines[0], lines  # no Dask log, no retries
    assert "Traceback" not in done.stderr
    assert all(image_problem(p) is None for p in (tmp_path / "f").iterdir())  # no broken frame, no temp file
    assert main(["-q", "render", str(small_file), "--frames", "0-1", "-o", str(pattern), "--size", "128",
                 "--workers", "1"]) == 0
    assert sorted(p.name for p in (tmp_path / "f").iterdir()) == ["h.0.exr", "h.1.exr"]
    assert all(image_problem(p) is None for p in (tmp_path / "f").iterdir())


# -- 4. OpenImageIO failures always have a reason --------------------------------------------------------
class _FakeOutput:
    """Stands in for OpenImageIO.ImageOutput: every call succeeds unless told otherwise, no error text."""

    def __init__(self, open_ok=True, write_ok=True, close_ok=True, data=b""):
        self.open_ok, self.write_ok, self.close_ok, self.data = open_ok, write_ok, close_ok, data
        self.name = None

    has_error = False

    def geterror(self):
        return ""

    def open(self, name, spec):
        self.name = name
        Path(name).write_bytes(self.data)
        return self.open_ok

    def write_image(self, pixels):
        return self.write_ok

    def close(self):
        return self.close_ok


@pytest.mark.parametrize("fake, reason", [
    (None, "OpenImageIO has no PNG writer"),
    (_FakeOutput(open_ok=False), "OpenImageIO could not create the file"),
    (_FakeOutput(write_ok=False), "OpenImageIO could not write the image"),
    (_FakeOutput(close_ok=False), "OpenImageIO could not finish the file (close failed)"),
    (_FakeOutput(), "OpenImageIO wrote an empty file"),  # every call "succeeded": the size check catches it
    (_FakeOutput(data=b"not a png at all"), "Not a PNG file"),  # the read-back catches it
])
def test_every_failed_write_names_the_file_and_a_reason(tmp_path, monkeypatch, fake, reason):
    import OpenImageIO as oiio

    out = tmp_path / "x.png"
    write_image(_image(1), out)
    old = out.read_bytes()

    class Output:
        create = staticmethod(lambda name: fake)

    monkeypatch.setattr(oiio, "ImageOutput", Output)
    with pytest.raises(FileFormatError) as info:
        write_image(_image(2), out)
    message = str(info.value)
    assert message.startswith(f"{out}: cannot write the image") and reason in message, message
    assert message.endswith("the old file is kept")
    assert out.read_bytes() == old
    assert [p.name for p in tmp_path.iterdir()] == ["x.png"]


@pytest.mark.parametrize("suffix", [".png", ".exr", ".tif"])
def test_broken_images_are_reported_with_a_reason_and_no_stray_output(tmp_path, capfd, suffix):
    good = write_image(_image(3, 64), tmp_path / f"good{suffix}")
    data = good.read_bytes()
    broken = {"truncated": data[: len(data) * 2 // 3], "empty": b"", "junk": os.urandom(2000)}
    for name, content in broken.items():
        p = tmp_path / f"{name}{suffix}"
        p.write_bytes(content)
        problem = image_problem(p)
        assert problem, name
        with pytest.raises(FileFormatError, match=rf"^{p}: cannot read the image: \S"):
            read_image(p)
    assert image_problem(good) is None
    (tmp_path / f"dir{suffix}").mkdir()
    assert image_problem(tmp_path / f"dir{suffix}") == "is a directory"
    with pytest.raises(FileFormatError, match="is a directory"):
        read_image(tmp_path / f"dir{suffix}")
    with pytest.raises(FileFormatError, match="is a directory, not an image file"):
        write_image(_image(), tmp_path / f"dir{suffix}")
    err = capfd.readouterr().err
    assert "libpng" not in err and err == "", err  # libpng's own prints are held back


# -- 3. the same image gives the same bytes --------------------------------------------------------------
def test_the_same_image_gives_the_same_bytes(tmp_path):
    import OpenImageIO as oiio

    img = _image(4, 40)
    first = {s: write_image(img, tmp_path / f"a{s}").read_bytes() for s in (".png", ".exr", ".tif")}
    time.sleep(1.1)  # a timestamp would have changed
    for s, data in first.items():
        assert write_image(img, tmp_path / f"b{s}").read_bytes() == data, s
        inp = oiio.ImageInput.open(str(tmp_path / f"b{s}"))
        assert inp.spec().getattribute("DateTime") is None, s
        inp.close()


# -- 2. farm: only complete frames are done; permanent errors are not retried -----------------------------
def test_frames_are_done_only_when_complete(small_file, tmp_path):
    outs = [tmp_path / f"h.{i}.png" for i in range(5)]
    farm.render_frame(str(small_file), None, str(outs[0]), {"size": 64})
    want = outs[0].read_bytes()
    outs[1].write_bytes(want[: len(want) // 2])  # truncated (a full disk before the fix)
    outs[2].write_bytes(b"")  # empty
    outs[3].write_bytes(b"\x89PNG\r\n\x1a\n" + os.urandom(500))  # corrupt
    before = outs[0].stat().st_mtime_ns
    got = farm.render_frames(small_file, range(5), tmp_path / "h.#.png", workers=1, size=64)
    assert got == outs
    assert outs[0].stat().st_mtime_ns == before  # complete: skipped
    for o in outs[1:]:
        assert o.read_bytes() == want, o.name  # re-rendered (a static groom: every frame is the same image)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(o.name for o in outs)


def test_output_problems_fail_before_any_task_is_submitted(small_file, tmp_path, monkeypatch):
    def no_cluster(*args, **kwargs):
        raise AssertionError("a cluster was started")

    monkeypatch.setattr(farm, "_client", no_cluster)
    (tmp_path / "h.2.png").mkdir()
    for overwrite in (False, True):
        with pytest.raises(FhmError, match=rf"^{tmp_path / 'h.2.png'}: is a directory where a frame's image goes"):
            farm.render_frames(small_file, range(4), tmp_path / "h.#.png", workers=1, size=32, overwrite=overwrite)
    with pytest.raises(FhmError, match=r"unsupported image type '\.jpg'"):
        farm.render_frames(small_file, [0], tmp_path / "h.#.jpg", workers=1, size=32)
    (tmp_path / "file").write_bytes(b"x")
    with pytest.raises(FhmError, match="a file is in the way of the output directory"):
        farm.render_frames(small_file, [0], tmp_path / "file" / "h.#.png", workers=1, size=32)
    with pytest.raises(FhmError, match="is a directory, not an image file"):
        farm.render_tiled(small_file, tmp_path / "h.2.png", tiles=2, size=32, workers=1)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "h.2.png"]


def _count_and_fail(log):
    with open(log, "a") as f:
        f.write("attempt\n")
    raise FhmError("permanently broken", file=log)


def _die():
    os.kill(os.getpid(), signal.SIGKILL)


@pytest.fixture
def by_value():
    """Ship this module's functions to the workers by value (the workers cannot import the tests)."""
    import cloudpickle

    module = sys.modules[__name__]
    cloudpickle.register_pickle_by_value(module)
    yield
    cloudpickle.unregister_pickle_by_value(module)


@pytest.mark.slow
def test_a_task_error_is_raised_once_not_retried_and_dask_stays_quiet(tmp_path, capfd, by_value):
    log = tmp_path / "attempts.txt"
    with pytest.raises(FhmError, match=rf"^{log}: permanently broken$"):
        farm.map_tasks(_count_and_fail, [(str(log),)], workers=1)
    assert log.read_text() == "attempt\n"  # once: FhmErrors are permanent
    out, err = capfd.readouterr()
    assert "distributed" not in err and "Traceback" not in err and "Compute Failed" not in err, err


@pytest.mark.slow
def test_a_bad_input_on_the_farm_gives_one_error_line(tmp_path, capfd):
    bad = tmp_path / "bad.usdc"
    bad.write_bytes(b"not usd")
    with pytest.raises(FhmError, match=rf"^{bad}: not a readable USD file"):  # an FhmError, not Dask's Exception
        farm.render_frames(bad, [0, 1], tmp_path / "f" / "h.#.png", workers=1, size=32)
    out, err = capfd.readouterr()
    assert err == "", err
    assert list((tmp_path / "f").iterdir()) == []


@pytest.mark.slow
def test_a_task_that_kills_its_worker_every_time_is_an_fhm_error(by_value):
    import dask

    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with pytest.raises(FhmError, match="died every time it was tried"):
            farm.map_tasks(_die, [()], workers=1)


# -- 3. tiles versus the untiled render ---------------------------------------------------------------
def test_the_tile_edges_lie_on_the_renderer_tiles():
    from fhm.render import _kernels

    assert farm.RASTER_TILE == _kernels.TILE
    assert farm.tile_edges(192, 3) == [0, 64, 128, 192]
    assert farm.tile_edges(384, 5) == [0, 64, 128, 256, 320, 384]
    assert farm.tile_edges(300, 7) == [0, 43, 86, 129, 171, 214, 257, 300]  # runs < 64: off the screen tiles


@pytest.mark.parametrize("size, tiles", [(192, 3), (300, 7), (512, 8)])
def test_tiles_are_the_untiled_render_bit_for_bit(groom_file, tmp_path, size, tiles):
    """Each tile is drawn as the renderer's 64-pixel screen tiles that hold it (the per-tile depth sort
    sees the same segments), then cut out, and projects in the full image's pixel frame, moved by its
    whole-pixel origin (fhm.render.pipeline._project): the stitched float image equals the untiled one
    exactly, on the screen tiles' edges (192 px in 3, 512 in 8) and off them (300 px in 7: 43-pixel
    runs). Before both, the 8-bit images differed by up to 9 levels in 184 pixels (300 px, 7 tiles)."""
    single, tiled = tmp_path / "single.exr", tmp_path / "tiled.exr"
    assert main(["-q", "render", str(groom_file), "-o", str(single), "--size", str(size)]) == 0
    farm.render_tiled(groom_file, tiled, tiles=tiles, size=size)  # no cluster: the tiles render here
    np.testing.assert_array_equal(read_image(tiled), read_image(single))
