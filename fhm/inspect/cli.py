"""``fhm inspect``: arguments and command (wired into :mod:`fhm.cli`).

Importing this module is cheap (no VTK): :func:`run` imports the scene when it runs.
"""

from __future__ import annotations

import argparse
import time

from ..errors import FhmError

COLOR_CHOICES = ("bundle", "branchCount", "thickness", "randomness")
CAMERA_CHOICES = ("auto", "paper", "front", "side", "top")


def _bundles(text: str):
    """``"0,5,10-20"`` -> [0, 5, 10, ..., 20]."""
    out = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part:
                lo, hi = part.split("-", 1)
                out.extend(range(int(lo), int(hi) + 1))
            elif part:
                out.append(int(part))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected bundle indices like 0,5,10-20, got {text!r}") from None
    if not out:
        raise argparse.ArgumentTypeError("no bundle index given")
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``fhm inspect`` to ``parser``."""
    parser.add_argument("input", metavar="IN",
                        help="groom or strands file (.usda/.usdc/.usd, third-party USD BasisCurves, .hair, .tfx)")
    parser.add_argument("--screenshot", metavar="OUT.png",
                        help="render offscreen (no display needed) to this PNG instead of opening a window")
    parser.add_argument("--size", default="1024,768", metavar="W,H", help="window/image size in pixels (default 1024,768)")
    parser.add_argument("--camera", choices=CAMERA_CHOICES, default="auto",
                        help="paper: the figures' camera (fhm.render.Camera.paper); front/side/top: fitted to the "
                             "hair; auto (default): paper for the paper head, else front")
    parser.add_argument("--color-by", choices=COLOR_CHOICES, default="bundle",
                        help="bundle: a colour per bundle (default); or a bundle attribute with a scalar bar")
    parser.add_argument("--frame", type=int, metavar="F", help="frame index of an animation file")
    parser.add_argument("--bundles", type=_bundles, metavar="LIST", help="only these bundles, e.g. 0,5,10-20")
    parser.add_argument("--groom", metavar="GROOM",
                        help="for a strands file: the groom it was expanded from, to show the bundles' attributes")
    parser.add_argument("--no-branches", action="store_true", help="hide the branch hairs (guides only)")
    parser.add_argument("--no-guides", action="store_true", help="hide the guides")
    parser.add_argument("--no-head", action="store_true", help="hide the head")
    parser.add_argument("--envelopes", action="store_true",
                        help="show bundle envelopes: a cone along each guide, radius = thickness at the root, "
                             "half-angle = randomness (grooms only)")
    parser.epilog = ("Keys in the window: g guides, b branches, h head, n envelopes, m next colour mode; "
                     "right-click a hair to show its bundle's attributes.")


def run(args) -> int:
    """Run ``fhm inspect`` with parsed ``args``; returns the exit status (FhmError for bad input)."""
    from . import _vtk

    if args.screenshot is None and not _vtk.has_display():
        raise FhmError("no display: use --screenshot OUT.png to render off screen")
    from pathlib import Path

    import fhm.io
    from fhm.model import Groom

    from .scene import Inspector, parse_size

    size = parse_size(args.size)
    if args.screenshot is not None:  # fail before loading and rendering
        out = Path(args.screenshot)
        if out.suffix.lower() != ".png":
            raise FhmError(f"screenshots are PNG: give a .png path, got '{out.suffix or out.name}'", file=str(out))
        if not out.parent.is_dir():
            raise FhmError(f"directory '{out.parent}' does not exist", file=str(out))
    obj = fhm.io.load(args.input)
    groom = None
    if args.groom is not None:
        groom = fhm.io.load(args.groom)
        if not isinstance(groom, Groom):
            raise FhmError("--groom must be a groom file (bundles), this holds strands", file=args.groom)
    options = dict(color_by=args.color_by, guides=not args.no_guides, branches=not args.no_branches,
                   head=not args.no_head, envelopes=args.envelopes, bundles=args.bundles, frame=args.frame,
                   groom=groom, size=size, camera=args.camera)
    if args.screenshot is not None:
        start = time.perf_counter()
        ins = Inspector(obj, off_screen=True, **options)
        try:
            ins.screenshot(args.screenshot)
        finally:
            ins.close()
        if not getattr(args, "quiet", False):
            print(f"wrote {args.screenshot}: {ins.arrays.n_hairs:,} hairs, {size[0]}x{size[1]}, "  # noqa: T201 (CLI output)
                  f"{time.perf_counter() - start:.2f} s")
        return 0
    ins = Inspector(obj, off_screen=False, **options)
    try:
        ins.show()
    finally:
        ins.close()
    return 0
