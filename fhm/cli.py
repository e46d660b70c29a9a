"""The ``fhm`` command line (DESIGN.md "CLI").

Heavy modules (pxr, numba, pyvista) are imported inside the subcommand that needs them, so
``fhm --help`` is instant. Every user error (:class:`fhm.errors.FhmError`, unreadable paths)
is printed as ``error: ...`` on stderr with exit status 2, never as a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

from . import __version__
from .errors import FhmError, NotImplementedYet

BENCHMARKS = ("storage", "generate", "render", "animate", "io", "scale", "fit")



# --------------------------------------------------------------------------------------------
# subcommands
# --------------------------------------------------------------------------------------------
def _cmd_groom(args) -> int:
    import fhm.generate
    import fhm.io

    if args.preset == "paper":
        if args.variant is not None:
            raise FhmError("--variant applies to --preset fig1 only")
        groom = fhm.generate.paper(seed=args.seed, randomness_scale=args.randomness_scale)
    else:
        if args.randomness_scale != 1.0:
            raise FhmError("--randomness-scale applies to --preset paper only")
        groom = fhm.generate.fig1(args.variant or "f", seed=args.seed)
    fhm.io.save(groom, args.output)
    _say(args, f"wrote {args.output}: {_n(groom.n_bundles, 'bundle')}, {_n(groom.total_hairs, 'hair')}, "
               f"{groom.storage_values:,} values")
    return 0


def _cmd_expand(args) -> int:
    import fhm.io
    from fhm.model import Groom

    groom = _pick_frame(fhm.io.load(args.input), args.frame, args.input)
    if not isinstance(groom, Groom):
        raise FhmError("is already explicit strands, not a groom: nothing to expand", file=args.input)
    import fhm.generate

    camera = None
    if args.space == "screen":
        from fhm.render import Camera

        camera = Camera.paper()
    strands = fhm.generate.expand(groom, space=args.space, camera=camera,
                                  translate_axis=_vector(args.translate_axis, "--translate-axis"))
    fhm.io.save(strands, args.output)
    _say(args, f"wrote {args.output}: {strands.n_strands:,} hairs, {strands.n_points:,} points "
               f"({strands.storage_values:,} values; the groom stores {groom.storage_values:,})")
    return 0


def _cmd_import(args) -> int:
    import fhm.io
    from fhm.model import Strands

    suffix = Path(args.input).suffix.lower()
    if suffix == ".hair":
        from fhm.io.cyhair import read_hair

        obj = read_hair(args.input, scale=args.scale if args.scale is not None else 1.0, z_up=args.z_up)
    else:
        if args.z_up:
            raise FhmError("--z-up applies to .hair files only (USD and .tfx files say their own axes)")
        obj = fhm.io.load(args.input)
        if args.scale is not None:
            if not isinstance(obj, Strands):
                raise FhmError("--scale applies to hair strands, this file holds a groom", file=args.input)
            obj = obj.with_(points=obj.flat_points * args.scale, widths=obj.widths * args.scale)
    if not isinstance(obj, Strands):
        raise FhmError("holds a fhm groom, not third-party hair: nothing to import", file=args.input)
    fhm.io.save(obj, args.output)
    _say(args, f"wrote {args.output}: {obj.n_strands:,} hairs, {obj.n_points:,} points")
    return 0


def _cmd_render(args) -> int:
    import fhm.io
    import fhm.render
    from fhm.model import Groom

    if args.size < 1 or args.size > 16384:
        raise FhmError(f"--size must be in [1, 16384], got {args.size}")
    if args.frames is not None:
        return _render_frames(args)
    if args.tiles is not None:
        from . import farm

        if args.workers is not None and args.scheduler is not None:
            raise FhmError("--workers starts a local cluster; --scheduler uses a running one: give one of them")
        fhm.io.load(args.input)  # bad input fails here, with the file named
        out = farm.render_tiled(args.input, args.output, size=args.size, tiles=args.tiles, frame=args.frame,
                                workers=args.workers or (None if args.scheduler else 1), scheduler=args.scheduler,
                                aa=not args.no_aa, space=args.space, guides_only=args.guides_only,
                                camera="paper" if args.camera == "auto" else args.camera)
        _say(args, f"wrote {out}: {args.size}x{args.size} from {args.tiles}x{args.tiles} tiles")
        return 0
    if args.workers is not None or args.scheduler is not None:
        raise FhmError("--workers and --scheduler render a frame range (--frames) or tiles (--tiles)")
    obj = _pick_frame(fhm.io.load(args.input), args.frame, args.input)
    camera = args.camera
    if camera == "auto":
        single = isinstance(obj, Groom) and obj.n_bundles == 1 and obj.head is None
        camera = "fig1" if single else "paper"
    cam = fhm.render.Camera.named(camera)
    if args.guides_only and not isinstance(obj, Groom):
        raise FhmError("--guides-only needs a groom file; this one holds explicit strands", file=args.input)
    img = fhm.render.render(obj, camera=cam, width=args.size, height=args.size, aa=not args.no_aa,
                            space=args.space, guides_only=args.guides_only,
                            translate_axis=_vector(args.translate_axis, "--translate-axis"))
    fhm.render.write_image(img, args.output)
    _say(args, f"wrote {args.output}: {args.size}x{args.size}, {'aliased' if args.no_aa else 'anti-aliased'}")
    return 0


def _cmd_fit(args) -> int:
    from .fit import cli as fit_cli

    return fit_cli.run(args)


def _cmd_inspect(args) -> int:
    from .inspect import cli as inspect_cli

    return inspect_cli.run(args)


def _cmd_export(args) -> int:
    from usd_exporters import cli as export_cli

    return export_cli.run(args)


def _render_frames(args) -> int:
    """``fhm render IN --frames A-B -o frames/name.####.png``: one Dask task per frame."""
    from tqdm import tqdm

    from . import farm
    from . import io as fhm_io

    if args.frame is not None:
        raise FhmError("give --frame (one image) or --frames (a range), not both")
    if args.workers is not None and not 1 <= args.workers <= 1024:
        raise FhmError(f"--workers must be in [1, 1024], got {args.workers}")
    if args.workers is not None and args.scheduler is not None:
        raise FhmError("--workers starts a local cluster; --scheduler uses a running one: give one of them")
    frames = farm.parse_frames(args.frames)
    farm.frame_path(args.output, frames[0])  # checks the pattern before any work
    obj_kind = fhm_io.load(args.input)  # bad input fails here, with the file named
    from fhm.model import Animation

    if isinstance(obj_kind, Animation):
        bad = [f for f in frames if f not in set(obj_kind.time_codes.tolist())]
        if bad:
            raise FhmError(f"frame {bad[0]:g} is not in the animation (time codes {obj_kind.time_codes[0]:g}-"
                           f"{obj_kind.time_codes[-1]:g})", file=args.input)
    with tqdm(total=len(frames), desc="frames", unit="frame", disable=args.quiet or None) as bar:
        outs = farm.render_frames(args.input, frames, args.output, workers=args.workers, scheduler=args.scheduler,
                                  overwrite=args.overwrite, progress=lambda done, total: bar.update(done - bar.n),
                                  size=args.size, aa=not args.no_aa, space=args.space,
                                  guides_only=args.guides_only, camera="paper" if args.camera == "auto"
                                  else args.camera)
    _say(args, f"wrote {len(outs)} frames: {outs[0]} .. {outs[-1]}")
    return 0


def _cmd_bench(args) -> int:
    names = BENCHMARKS if args.name == "all" else (args.name,)
    docs = []
    for name in names:
        try:
            module = importlib.import_module(f"benchmarks.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"benchmarks.{name}":
                raise
            if args.name == "all":
                continue
            raise NotImplementedYet(f"`fhm bench {name}` is not built yet") from None
        kwargs = {"quick": True} if args.quick and "quick" in module.run.__code__.co_varnames else {}
        if args.workers:
            if "workers" not in module.run.__code__.co_varnames:
                raise FhmError(f"--workers applies to `fhm bench scale`, not `{name}`")
            from benchmarks.scale import _workers

            kwargs["workers"] = _workers(args.workers)
        if args.scheduler:
            if "scheduler" not in module.run.__code__.co_varnames:
                raise FhmError(f"--scheduler applies to `fhm bench scale`, not `{name}`")
            kwargs["scheduler"] = args.scheduler
        doc = module.run(**kwargs)
        docs.append(doc)
        print(f"## {name}")
        from benchmarks._common import generic_table

        print(module.table(doc) if hasattr(module, "table") else generic_table(doc))
        print()
    if args.json:
        from benchmarks._common import write_json

        write_json(docs[0] if len(docs) == 1 else {"benchmark": "all", "results": docs}, args.json)
        _say(args, f"wrote {args.json}")
    return 0


def _cmd_reproduce(args) -> int:
    from . import reproduce

    path = reproduce.run(Path(args.out), quick=args.quick, progress=not args.quiet, hair=args.hair,
                         scheduler=args.scheduler)
    _say(args, f"wrote {path}")
    return 0


def _pick_frame(obj, frame: float | None, path: str):
    """The groom of animation ``obj`` at time code ``frame`` (default: its first frame); others as they are."""
    from fhm.model import Animation

    if isinstance(obj, Animation):
        return obj.frame(0) if frame is None else obj.frame_at_time(frame)
    if frame is not None:
        raise FhmError("--frame applies to animation files (fhm animate output); this file is not animated",
                       file=path)
    return obj


def _cmd_animate(args) -> int:
    import fhm.animate
    import fhm.io
    from fhm.model import Animation, Groom

    groom = fhm.io.load(args.input)
    if isinstance(groom, Animation):
        groom = groom.frame(-1) if args.continue_ else groom.groom
    if not isinstance(groom, Groom):
        raise FhmError("holds explicit strands; animation moves the guides of a groom", file=args.input)
    if not 1 <= args.frames <= 100_000:
        raise FhmError(f"--frames must be in [1, 100000], got {args.frames}")
    wind = _vector(args.wind, "--wind") if args.wind is not None else None
    from tqdm import tqdm

    with tqdm(total=args.frames, desc="simulating", unit="frame", disable=args.quiet or None) as bar:
        anim = fhm.animate.simulate(groom, frames=args.frames, wind=wind, randomness_gain=args.randomness_gain,
                                    fps=args.fps, start_frame=0.0, progress=lambda done: bar.update(done - bar.n))
    fhm.io.save(anim, args.output)
    _say(args, f"wrote {args.output}: {anim.n_frames} frames of {_n(groom.n_bundles, 'guide')} at {anim.fps:g} fps "
               f"(time codes {anim.time_codes[0]:g}-{anim.time_codes[-1]:g})")
    return 0


def _vector(text: str | None, flag: str):
    """``"X,Y,Z"`` -> a tuple of 3 finite floats (None stays None)."""
    if text is None:
        return None
    try:
        v = tuple(float(p) for p in text.split(","))
    except ValueError:
        v = ()
    if len(v) != 3 or not all(abs(c) < float("inf") for c in v):
        raise FhmError(f"{flag} takes three numbers X,Y,Z, got {text!r}")
    return v


def _n(count: int, noun: str) -> str:
    return f"{count:,} {noun}{'' if count == 1 else 's'}"


def _say(args, text: str) -> None:
    if not getattr(args, "quiet", False):
        print(text)


# --------------------------------------------------------------------------------------------
# parser
# --------------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="fhm",
        description="The fractional hair model: hair as bundles (one guide + four attributes), "
                    "expanded, rendered, animated, inspected and exported to USD.",
        epilog="Run `fhm COMMAND --help` for the options of each command.")
    p.add_argument("--version", action="version", version=f"fhm {__version__}")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)

    def cmd(name, help, func):
        sp = sub.add_parser(name, help=help, description=help)
        sp.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS,
                        help="print nothing but errors")
        sp.set_defaults(func=func)
        return sp

    sp = cmd("groom", "make a groom from a preset (the paper's head, or a Fig. 1 bundle)", _cmd_groom)
    sp.add_argument("--preset", choices=("paper", "fig1"), required=True,
                    help="paper: 1722 bundles, 76,619 hairs on an ellipsoid head; fig1: one bundle of Fig. 1")
    sp.add_argument("--variant", choices=tuple("abcdef"), help="Fig. 1 variant (with --preset fig1; default f)")
    sp.add_argument("--seed", type=int, default=0, help="random seed of the groom and its branches (default 0)")
    sp.add_argument("--randomness-scale", type=float, default=1.0,
                    help="scale the bundles' randomness (paper preset; Fig. 6 uses a large value)")
    sp.add_argument("-o", "--output", required=True, metavar="OUT", help="output .usda, .usdc or .usd")

    sp = cmd("expand", "expand a groom into the per-strand baseline (every hair explicit)", _cmd_expand)
    sp.add_argument("input", metavar="IN", help="groom file (.usda/.usdc/.usd)")
    sp.add_argument("-o", "--output", required=True, metavar="OUT", help="output strands file")
    sp.add_argument("--space", choices=("object", "screen"), default="object",
                    help="object: view-independent 3D branches (default); screen: the paper's image-plane "
                         "branches for the paper camera")
    sp.add_argument("--frame", type=float, help="time code of an animation file to expand (default: its first)")
    sp.add_argument("--translate-axis", metavar="X,Y,Z",
                    help="restrict branch translation to one world direction (Fig. 1(c): 1,0,0; 1(d): 0,1,0)")

    sp = cmd("render", "render a groom, strands or animation to an image", _cmd_render)
    sp.add_argument("input", metavar="IN", help="groom, strands or (later) animation file")
    sp.add_argument("-o", "--output", required=True, metavar="OUT", help=".png (8-bit sRGB), .exr (float) or .tif")
    sp.add_argument("--size", type=int, default=512, help="image width and height in pixels (default 512)")
    sp.add_argument("--no-aa", action="store_true", help="aliased 1-pixel lines (Fig. 3, 7)")
    sp.add_argument("--guides-only", action="store_true", help="draw only the guides of a groom (Fig. 3, 4)")
    sp.add_argument("--space", choices=("screen", "object"), default="screen",
                    help="where branches are generated: screen (the paper, default) or object")
    sp.add_argument("--camera", choices=("auto", "paper", "fig1", "front", "side", "back", "three-quarter", "top"),
                    default="auto", help="paper (= front): the figures' view; fig1: a close view of one bundle; "
                                         "side, back, three-quarter, top: other views of the paper head; auto picks "
                                         "fig1 for a single headless bundle, else paper")
    sp.add_argument("--frame", type=float, help="time code of an animation file to render (default: its first)")
    sp.add_argument("--frames", metavar="A-B", help="render a frame range (1-240, 1,5,10-20) on a Dask cluster; "
                                                    "-o is then a pattern like frames/hair.####.png")
    sp.add_argument("--workers", type=int, metavar="N", help="with --frames: local cluster of N processes "
                                                             "(default: one per core)")
    sp.add_argument("--scheduler", metavar="ADDRESS", help="with --frames: a running dask scheduler, tcp://host:port")
    sp.add_argument("--overwrite", action="store_true", help="with --frames: re-render frames that exist")
    sp.add_argument("--tiles", type=int, metavar="T", help="render one huge frame as T x T tiles, one Dask task each")
    sp.add_argument("--translate-axis", metavar="X,Y,Z",
                    help="restrict branch translation to one world direction (Fig. 1(c): 1,0,0; 1(d): 0,1,0)")

    sp = cmd("animate", "simulate guides under wind and write a time-sampled USD file", _cmd_animate)
    sp.add_argument("input", metavar="IN", help="groom file (an animation file restarts from its rest pose)")
    sp.add_argument("-o", "--output", required=True, metavar="OUT", help="output .usdc/.usda/.usd (time-sampled)")
    sp.add_argument("--frames", type=int, default=21,
                    help="frames to write: frame 0 (time code 0) is the rest pose (default 21: frames 0-20)")
    sp.add_argument("--wind", default=None, metavar="X,Y,Z",
                    help="wind acceleration in m/s^2 (default 4,0,0 = fhm.animate.DEFAULT_WIND: from the left of the "
                         "paper's screen, with gusts)")
    sp.add_argument("--randomness-gain", type=float, default=0.0, metavar="K",
                    help="randomness grows with deformation: r = r_rest (1 + K d), d the guide's mean displacement "
                         "over its length; 0 keeps it constant (Fig. 8), 20 is Fig. 9's")
    sp.add_argument("--fps", type=float, default=24.0, help="frames per second (default 24)")
    sp.add_argument("--continue", dest="continue_", action="store_true",
                    help="with an animation file as IN: start from its last frame instead of its rest pose")

    from .inspect.cli import add_arguments as add_inspect_arguments

    sp = cmd("inspect", "look at bundles in PyVista (interactive, or --screenshot offscreen)", _cmd_inspect)
    add_inspect_arguments(sp)

    from usd_exporters.cli import add_arguments as add_export_arguments

    sp = cmd("export", "write pipeline-ready USD for a DCC (Blender, Houdini, Unreal, usdview)", _cmd_export)
    add_export_arguments(sp)

    sp = cmd("import", "convert third-party hair (.hair, .tfx, .usd) to a strands file", _cmd_import)
    sp.add_argument("input", metavar="IN", help="cyHair .hair, TressFX .tfx (v3/v4), or USD with BasisCurves")
    sp.add_argument("-o", "--output", required=True, metavar="OUT", help="output .usda/.usdc/.usd (or .hair)")
    sp.add_argument("--scale", type=float, metavar="S",
                    help="multiply coordinates and widths by S (e.g. 0.01 for a centimetre .hair file); .tfx is "
                         "converted from centimetres and USD by its metersPerUnit already")
    sp.add_argument("--z-up", action="store_true", help="the .hair file is Z-up: turn it to fhm's Y-up")

    from .fit.cli import add_arguments as add_fit_arguments

    sp = cmd("fit", "fit bundles to measured hair (strands file, .hair, .tfx)", _cmd_fit)
    add_fit_arguments(sp)

    sp = cmd("bench", "run benchmarks (each compared against a peer measured in the same run)", _cmd_bench)
    sp.add_argument("name", nargs="?", default="all", choices=(*BENCHMARKS, "all"))
    sp.add_argument("--json", metavar="OUT", help="write the result as JSON (DESIGN.md's shape)")
    sp.add_argument("--quick", action="store_true", help="smaller cases, fewer repetitions")
    sp.add_argument("--workers", metavar="N,M", help="scale: also time rendering frames on Dask with these worker "
                                                     "counts against the single-process loop")
    sp.add_argument("--scheduler", metavar="ADDRESS", help="scale: run each size as a task on this dask scheduler")

    sp = cmd("reproduce", "regenerate the paper's results as a report (reports/REPORT.md)", _cmd_reproduce)
    sp.add_argument("--out", default="reports", metavar="DIR", help="output directory (default: reports)")
    sp.add_argument("--quick", action="store_true", help="smaller studies, fewer repetitions")
    sp.add_argument("--hair", action="append", default=[], metavar="FILE",
                    help="also fit this hair file (.hair, .tfx, USD curves) in the fitting study; repeatable")
    sp.add_argument("--scheduler", metavar="ADDRESS",
                    help="run the scale study and the fitting sweep on this dask scheduler (tcp://host:port)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``fhm`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)  # usage errors exit with status 2 (argparse)
    try:
        return int(args.func(args) or 0)
    except FhmError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # unreadable or unwritable paths outside fhm.io
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except MemoryError:
        print("error: out of memory; try fewer hairs or a smaller size", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
