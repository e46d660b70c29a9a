"""``fhm inspect``: arguments and command (wired into :mod:`fhm.cli`).

Importing this module is cheap (no VTK): :func:`run` imports the scene when it runs.
"""

from __future__ import annotations

import argparse
import re
import sys
import time

from ..errors import FhmError

COLOR_CHOICES = ("bundle", "branchCount", "thickness", "randomness")
CAMERA_CHOICES = ("auto", "paper", "front", "side", "top")


class BundleRanges(tuple):
    """``--bundles``: the ranges (lo, hi), inclusive, as given; expanded only once checked (:func:`select_bundles`)."""

    @property
    def count(self) -> int:
        return sum(hi - lo + 1 for lo, hi in self)

    def __str__(self) -> str:
        return ",".join(str(lo) if lo == hi else f"{lo}-{hi}" for lo, hi in self)


def _bundles(text: str) -> BundleRanges:
    """``"0,5,10-20"`` -> the ranges ((0, 0), (5, 5), (10, 20)), never expanded here; at most
    :data:`fhm.model.limits.MAX_HAIRS` indices in all."""
    from ..model import limits

    shown = text if len(text) <= 60 else text[:57] + "..."
    ranges = []
    total = 0
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        m = re.fullmatch(r"([0-9]{1,12})(?:-([0-9]{1,12}))?", part)
        if not m:
            raise argparse.ArgumentTypeError(f"expected bundle indices >= 0 like 0,5,10-20, got {shown!r}")
        lo = int(m[1])
        hi = lo if m[2] is None else int(m[2])
        if hi < lo:
            raise argparse.ArgumentTypeError(f"the range {part!r} runs backwards: write it low-high, like {hi}-{lo}")
        total += hi - lo + 1
        if total > limits.MAX_HAIRS:
            raise argparse.ArgumentTypeError(f"{shown!r} names more than {limits.MAX_HAIRS:,} bundles "
                                             "(fhm.model.limits.MAX_HAIRS): give fewer")
        ranges.append((lo, hi))
    if not ranges:
        raise argparse.ArgumentTypeError("no bundle index given")
    return BundleRanges(ranges)


def select_bundles(bundles, obj, groom=None):
    """The int64 array of ``--bundles`` for ``obj`` (a Groom, Strands or Animation), in the order given
    without repeats; None stays None. An index past the groom's bundles (or, for strands without
    ``groom``, past the file's bundle ids) is an FhmError, raised before anything is expanded."""
    import numpy as np

    from ..model import Groom, Strands

    if bundles is None:
        return None
    ranges = bundles if isinstance(bundles, BundleRanges) else BundleRanges((int(b), int(b)) for b in bundles)
    if isinstance(obj, Strands):
        if groom is not None:
            n, what = groom.n_bundles, f"the groom has {_count(groom.n_bundles)} (0-{groom.n_bundles - 1})"
        else:
            bid = obj.bundle_id
            n = int(bid.max()) + 1 if len(bid) and bid.max() >= 0 else 0
            what = f"the file's bundle ids are 0-{n - 1}" if n else "the file's hairs belong to no bundle"
    else:
        g = obj if isinstance(obj, Groom) else getattr(obj, "groom", None)
        if not isinstance(g, Groom):  # not hair fhm knows: the scene says so
            return np.fromiter((i for lo, hi in ranges for i in range(lo, hi + 1)), np.int64)
        n, what = g.n_bundles, f"the groom has {_count(g.n_bundles)} (0-{g.n_bundles - 1})"
    for lo, hi in ranges:
        if hi >= n:
            raise FhmError(f"--bundles {lo if lo == hi else f'{lo}-{hi}'}: no such bundle; {what}")
    sel = np.concatenate([np.arange(lo, hi + 1, dtype=np.int64) for lo, hi in ranges])
    _, first = np.unique(sel, return_index=True)
    return sel[np.sort(first)]


def _count(n: int) -> str:
    return f"{n:,} bundle{'' if n == 1 else 's'}"


def _size(text: str) -> tuple[int, int]:
    """``--size``: "W,H", "WxH" or one number (square), each in [16, 8192]; an FhmError naming the flag."""
    parts = str(text).lower().replace("x", ",").split(",")
    try:
        size = [int(p) for p in parts]
    except ValueError:
        size = []
    if len(size) == 1:
        size *= 2
    if len(size) != 2 or not all(16 <= v <= 8192 for v in size):
        raise FhmError(f"--size must be W,H in pixels, each in [16, 8192] (e.g. 1024,768), got {text!r}")
    return size[0], size[1]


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
    from pathlib import Path

    size = _size(args.size)  # every argument is checked before the display, the files and VTK
    if args.frame is not None and not 0 <= args.frame <= 10_000_000:
        raise FhmError(f"--frame must be a frame index in [0, 10000000], got {args.frame}")
    if args.screenshot is not None:  # fail before loading and rendering
        out = Path(args.screenshot)
        if out.suffix.lower() != ".png":
            raise FhmError(f"screenshots are PNG: give a .png path, got '{out.suffix or out.name}'", file=str(out))
        if not out.parent.is_dir():
            raise FhmError(f"directory '{out.parent}' does not exist", file=str(out))
        if out.is_dir():
            raise FhmError("is a directory: give a file name for the screenshot", file=str(out))
    from . import _vtk

    if args.screenshot is None and not _vtk.has_display():
        raise FhmError("no display: use --screenshot OUT.png to render off screen")
    import fhm.io
    from fhm.model import Groom

    from .scene import Inspector

    obj = fhm.io.load(args.input)
    groom = None
    if args.groom is not None:
        groom = fhm.io.load(args.groom)
        if not isinstance(groom, Groom):
            raise FhmError("--groom must be a groom file (bundles), this holds strands", file=args.groom)
    bundles = select_bundles(args.bundles, obj, groom)
    options = dict(color_by=args.color_by, guides=not args.no_guides, branches=not args.no_branches,
                   head=not args.no_head, envelopes=args.envelopes, bundles=bundles, frame=args.frame,
                   groom=groom, size=size, camera=args.camera)
    if args.screenshot is not None:
        start = time.perf_counter()
        ins = Inspector(obj, off_screen=True, **options)
        one = ins.constant(args.color_by)
        if one is not None and not getattr(args, "quiet", False):
            note = f"note: --color-by {args.color_by}: every bundle drawn has {one:.3g}, so the hair is one colour"
            print(note, file=sys.stderr)  # noqa: T201 (CLI output)
        try:
            ins.screenshot(args.screenshot)
        finally:
            ins.close()
        if not getattr(args, "quiet", False):
            shown = ins.shown_hairs
            hairs = f"{shown:,} hairs" if shown == ins.arrays.n_hairs else f"{shown:,} of {ins.arrays.n_hairs:,} hairs"
            print(f"wrote {args.screenshot}: {hairs}, {size[0]}x{size[1]}, "  # noqa: T201 (CLI output)
                  f"{time.perf_counter() - start:.2f} s")
        return 0
    ins = Inspector(obj, off_screen=False, **options)
    try:
        ins.show()
    finally:
        ins.close()
    return 0
