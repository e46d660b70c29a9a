"""Frames as tasks on a real Dask cluster (issue #10): same pixels as one process, survives a killed worker."""

import os
import signal

import numpy as np
import pytest

import fhm
import fhm.animate
from fhm import farm
from fhm.cli import main
from fhm.errors import FhmError
from fhm.render.image import read_image


def test_orphaned_temp_files_are_swept_and_nothing_else(tmp_path):
    from fhm._files import atomic_path, remove_orphans

    out = tmp_path / "h.0001.png"
    with atomic_path(out) as tmp:  # the real temp-file name a writer uses
        tmp.write_bytes(b"x")
        orphan = tmp.with_name(tmp.name.replace(str(os.getpid()), "777"))
        orphan.write_bytes(b"half")
    keep = [out, tmp_path / ".h.0001.tmpnotes.png", tmp_path / ".h.0002.tmp777.png", tmp_path / ".h.0001.tmp777.exr"]
    for k in keep[1:]:
        k.write_bytes(b"k")
    assert remove_orphans(out) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(k.name for k in keep)


def test_parse_frames_and_patterns():
    assert farm.parse_frames("1-4") == [1.0, 2.0, 3.0, 4.0]
    assert farm.parse_frames("1,5,3-4,5") == [1.0, 5.0, 3.0, 4.0]
    assert farm.frame_path("out/hair.####.png", 7).as_posix() == "out/hair.0007.png"
    assert farm.frame_path("f#.exr", 12).as_posix() == "f12.exr"
    for bad in ("1-", "a", "5-1", ""):
        with pytest.raises(FhmError):
            farm.parse_frames(bad)
    for bad in ("hair.png", "a##b##.png"):
        with pytest.raises(FhmError, match="one run of #"):
            farm.frame_path(bad, 1)


@pytest.fixture(scope="module")
def anim_file(tmp_path_factory):
    anim = fhm.animate.simulate(fhm.generate.fig1("f"), frames=12, start_frame=0.0)
    return fhm.io.save(anim, tmp_path_factory.mktemp("anim") / "wind.usdc")


def _reference(anim_file, frame, tmp_path):
    out = tmp_path / f"ref{frame:g}.png"
    farm.render_frame(str(anim_file), frame, str(out), {"size": 96, "camera": "fig1"})
    return read_image(out)


@pytest.mark.slow
def test_cluster_frames_equal_single_process_renders(anim_file, tmp_path):
    frames = [0.0, 3.0, 7.0, 11.0]
    outs = farm.render_frames(anim_file, frames, tmp_path / "c" / "h.####.png", workers=2, size=96, camera="fig1")
    assert [p.name for p in outs] == ["h.0000.png", "h.0003.png", "h.0007.png", "h.0011.png"]
    for f, p in zip(frames, outs):
        np.testing.assert_array_equal(read_image(p), _reference(anim_file, f, tmp_path))  # bit for bit
    first = outs[0].stat().st_mtime_ns
    farm.render_frames(anim_file, frames, tmp_path / "c" / "h.####.png", workers=1, size=96, camera="fig1")
    assert outs[0].stat().st_mtime_ns == first  # existing frames are skipped...
    orphan = outs[0].with_name(".h.0000.tmp4242.png")  # what a worker SIGKILLed mid-write leaves
    orphan.write_bytes(b"half a png")
    farm.render_frames(anim_file, frames[:1], tmp_path / "c" / "h.####.png", workers=1, size=96, camera="fig1",
                       overwrite=True)
    assert outs[0].stat().st_mtime_ns != first  # ...unless overwrite
    assert sorted(p.name for p in outs[0].parent.iterdir()) == sorted(p.name for p in outs)  # orphan swept


@pytest.mark.slow
def test_a_killed_worker_still_yields_every_frame_exactly_once(anim_file, tmp_path):
    from distributed import Client, LocalCluster

    frames = [float(f) for f in range(12)]
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with Client(cluster) as client:  # closed before the farm's own client starts: one client at a time,
            pids = list(client.run(os.getpid).values())  # as for a user (two in one process raced in CI)
        killed = []

        def kill_one(done, total):
            if done >= 2 and not killed:  # mid-run: frames are still queued or running
                os.kill(pids[0], signal.SIGKILL)
                killed.append(pids[0])

        outs = farm.render_frames(anim_file, frames, tmp_path / "k" / "h.##.png", scheduler=cluster.scheduler_address,
                                  progress=kill_one, size=96, camera="fig1")
    assert killed
    names = sorted(p.name for p in (tmp_path / "k").iterdir())
    assert names == [f"h.{f:02d}.png" for f in range(12)]  # every frame, once, no temp files left
    for f, p in zip(frames, outs):
        np.testing.assert_array_equal(read_image(p), _reference(anim_file, f, tmp_path))


def test_cli_frame_range_errors(anim_file, tmp_path, capsys):
    assert main(["render", str(anim_file), "--frames", "0-20", "-o", str(tmp_path / "h.####.png")]) == 2
    assert "frame 12 is not in the animation" in capsys.readouterr().err
    assert main(["render", str(anim_file), "--frames", "0-2", "-o", str(tmp_path / "h.png")]) == 2
    assert "one run of #" in capsys.readouterr().err
    assert main(["render", str(anim_file), "-o", str(tmp_path / "x.png"), "--workers", "2"]) == 2
    assert "(--frames) or tiles (--tiles)" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


@pytest.mark.slow
def test_sweeps_run_as_tasks_on_a_running_scheduler():
    from distributed import LocalCluster

    from benchmarks import scale
    from fhm.study import reproduce

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        address = cluster.scheduler_address
        assert farm.map_tasks(pow, [(2, 3), (3, 2), (5, 1)], scheduler=address) == [8, 9, 5]  # in order
        doc = scale.run(sizes=(1000, 2000), max_baseline=1000, scheduler=address)
        assert [c["hairs"] for c in doc["cases"]] == [1000, 2000]
        assert "bytes_strands" in doc["cases"][0] and "bytes_strands" not in doc["cases"][1]
        tail = reproduce.Path(__file__).parent / "data" / "tressfx" / "ponytail_tail.tfx"
        (fit_doc,) = farm.map_tasks(reproduce._fit_study, [(str(tail), "tail")], scheduler=address)
        assert fit_doc["name"] == "tail" and fit_doc["strands"] == 255
    assert farm.map_tasks(pow, [(2, 2)]) == [4]  # no cluster: plain calls


@pytest.mark.slow
def test_a_huge_frame_as_tiles_on_a_cluster_equals_the_plain_render(tmp_path):
    from fhm.render import Camera, render

    groom = fhm.generate.paper(seed=0)
    path = fhm.io.save(groom, tmp_path / "paper.usdc")
    out = tmp_path / "big.exr"
    assert main(["-q", "render", str(path), "-o", str(out), "--size", "192", "--tiles", "3", "--workers", "2"]) == 0
    tiled = read_image(out)
    plain = render(groom, camera=Camera.paper(192, 192), width=192, height=192)
    assert tiled.shape == plain.shape
    np.testing.assert_allclose(tiled, plain, atol=1e-4)  # the same image up to float rounding at tile seams


@pytest.mark.slow
def test_every_render_option_reaches_frames_and_tiles(tmp_path):
    """One RenderOptions for every path: --translate-axis, --camera auto, --shading diagram and --line-width are
    not dropped (issues 14, 20)."""
    bundle = fhm.io.save(fhm.generate.fig1("c"), tmp_path / "fig1c.usda")
    far = fhm.Strands(fhm.generate.expand(fhm.generate.fig1("f")).points * 30.0 + np.float32([2.0, 0, 0]), widths=0.02)  # no named view sees it
    foreign = fhm.io.save(far, tmp_path / "far.usda")
    for src, flags in ((bundle, ["--translate-axis", "1,0,0", "--shading", "diagram", "--line-width", "2"]),
                       (foreign, [])):
        common = ["-q", "render", str(src), "--size", "64", *flags]
        single, tiled = tmp_path / f"{src.stem}.png", tmp_path / f"{src.stem}-tiles.png"
        assert main([*common, "-o", str(single)]) == 0
        assert main([*common, "-o", str(tiled), "--tiles", "2", "--workers", "1"]) == 0
        assert main([*common, "-o", str(tmp_path / f"{src.stem}.#.png"), "--frames", "0", "--workers", "1"]) == 0
        want = read_image(single)
        assert want[..., :3].std(axis=(0, 1)).max() > 2e-3  # hair in view (an empty frame: < 1e-4)
        np.testing.assert_allclose(read_image(tiled), want, atol=1.5 / 255)
        np.testing.assert_array_equal(read_image(tmp_path / f"{src.stem}.0.png"), want)
    plain = tmp_path / "plain.png"  # the option matters: without it the image differs
    assert main(["-q", "render", str(bundle), "--size", "64", "-o", str(plain)]) == 0
    moved = np.abs(read_image(plain) - read_image(tmp_path / "fig1c.png")).max(axis=-1) > 1.5 / 255
    assert moved.sum() > 10, moved.sum()


def test_a_rerun_says_it_kept_the_frames_already_there(anim_file, tmp_path, capsys):
    for f in (0, 1):  # frames made one by one, as a finished earlier run leaves them
        assert main(["render", str(anim_file), "--frame", str(f), "--size", "24", "-o", str(tmp_path / f"h.{f:04d}.png")]) == 0
    capsys.readouterr()
    assert main(["render", str(anim_file), "--frames", "0-1", "--size", "24", "-o", str(tmp_path / "h.####.png")]) == 0
    said = capsys.readouterr().out
    assert "wrote 0 frames, kept 2 frames already there (--overwrite renders them again)" in said, said
