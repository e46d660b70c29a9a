"""``fhm fit``: arguments and command (wired into :mod:`fhm.cli`).

``fhm fit IN -o OUT --bundles K [--points P] [--seed S] [--json OUT.json] [--no-image]``
reads explicit hair (a Strands file, .hair, .tfx or third-party USD curves), fits a Groom of at
most K bundles (:func:`fhm.fit.fit`), writes it, and reports storage and fidelity
(:func:`fhm.fit.evaluate`) on stdout and, with ``--json``, as a JSON document::

    {"command": "fit", "input": ..., "output": ..., "seed": ..., "fit_s": ...,
     "input_strands", "bundles", "points", "hairs_per_bundle",
     "storage": {groom_values, strands_values, values_ratio, groom_bytes, strands_bytes, bytes_ratio},
     "geometry": {mean_strand_length, forward_mean, forward_p95, backward_mean, backward_p95,
                  symmetric_mean, symmetric_p95, relative_* of each},
     "image": {size, rmse, ssim}}          # absent with --no-image

Importing this module is cheap; :func:`run` imports the rest when it runs.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from ..errors import FhmError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``fhm fit`` to ``parser``."""
    parser.add_argument("input", metavar="IN", help="explicit hair: strands .usd/.usda/.usdc, .hair, .tfx")
    parser.add_argument("-o", "--output", required=True, metavar="OUT", help="fitted groom .usdc/.usda/.usd")
    parser.add_argument("--bundles", type=int, required=True, metavar="K",
                        help="number of bundles (K > strands gives one bundle per strand)")
    parser.add_argument("--points", type=int, default=None, metavar="P",
                        help="points per guide (default: the most common point count of the input)")
    parser.add_argument("--seed", type=int, default=0, help="k-means++ seed, also the groom's branch seed (default 0)")
    parser.add_argument("--json", metavar="OUT.json", help="write the fit report as JSON")
    parser.add_argument("--shape-rank", type=int, default=0, metavar="R",
                        help="fit the fractional-shape extension: R >= 2 shape modes per bundle (primvars:fhm:shapeModes; "
                             "2 follow the root offset), randomness 0; default 0: the paper's four attributes")
    parser.add_argument("--image-size", type=int, default=256, metavar="N",
                        help="render size of the image error (default 256)")
    parser.add_argument("--no-image", action="store_true", help="skip the image error (no rendering)")


def _summary(doc: dict) -> str:
    s, g = doc["storage"], doc["geometry"]
    lines = [
        f"fitted {doc['input_strands']} strands into {doc['bundles']} bundles "
        f"({doc['hairs_per_bundle']:.1f} hairs per bundle, {doc['points']} points per guide) in {doc['fit_s']:.2f} s",
        f"storage: {s['groom_values']} values vs {s['strands_values']} ({s['values_ratio']:.1f}x); "
        f".usdc {s['groom_bytes']} bytes vs {s['strands_bytes']} ({s['bytes_ratio']:.1f}x)",
        f"geometry: mean strand distance {g['symmetric_mean']:.4g} (relative {g['relative_symmetric_mean']:.4f}), "
        f"p95 {g['symmetric_p95']:.4g} (relative {g['relative_symmetric_p95']:.4f})",
    ]
    if "image" in doc:
        im = doc["image"]
        lines.append(f"image ({im['size']}px): RMSE {im['rmse']:.4f}, SSIM {im['ssim']:.4f}")
    return "\n".join(lines) + "\n"


MAX_GUIDE_POINTS = 10_000
"""Most ``--points`` per guide (the input's strands, resampled to that many points, are capped too)."""


def _check_output(path: str, flag: str) -> None:
    from pathlib import Path

    if not str(path).strip():
        raise FhmError(f"{flag} needs a file name, got {path!r}")
    out = Path(path)
    if out.is_dir():
        raise FhmError("is a directory: give a file name", file=str(path))
    if not out.parent.is_dir():
        raise FhmError(f"directory '{out.parent}' does not exist", file=str(path))


def run(args) -> int:
    """Run ``fhm fit``; raises :class:`fhm.errors.FhmError` on bad input.

    Every argument is checked before the input is read; the fit and its evaluation run before
    anything is written; then OUT and the ``--json`` report are written, each atomically (a temp
    file renamed over the path), so a failure leaves neither behind.
    """
    from .. import io
    from .._files import atomic_path
    from ..io.formats import format_for
    from ..model import Strands, limits
    from .fitting import fit_details
    from .metrics import evaluate

    if not 1 <= args.bundles <= limits.MAX_HAIRS:
        raise FhmError(f"--bundles must be in [1, {limits.MAX_HAIRS}], got {args.bundles}")
    if args.points is not None and not 2 <= args.points <= MAX_GUIDE_POINTS:
        raise FhmError(f"--points must be in [2, {MAX_GUIDE_POINTS}], got {args.points}")
    if not args.no_image and not 8 <= args.image_size <= 4096:
        raise FhmError(f"--image-size must be in [8, 4096], got {args.image_size}")
    if args.shape_rank and not 2 <= args.shape_rank <= 16:
        raise FhmError(f"--shape-rank must be 0 or in [2, 16], got {args.shape_rank}")
    _check_output(args.output, "-o")
    format_for(args.output, "write", "Groom")  # a bad OUT fails before IN is read
    if args.json is not None:
        _check_output(args.json, "--json")
    obj = io.load(args.input)
    if not isinstance(obj, Strands):
        raise FhmError(f"holds a {type(obj).__name__}, not explicit hair; fit needs strands "
                       "(fhm expand or fhm import makes them)", file=args.input)
    if args.points is not None and obj.n_strands * args.points > limits.MAX_POINTS:
        raise FhmError(f"--points {args.points} for {obj.n_strands:,} strands is {obj.n_strands * args.points:,} "
                       f"points, over the cap of {limits.MAX_POINTS:,} (fhm.model.limits.MAX_POINTS): "
                       f"give at most --points {max(limits.MAX_POINTS // obj.n_strands, 2)}", file=args.input)
    t0 = time.perf_counter()
    f = fit_details(obj, args.bundles, seed=args.seed, points=args.points, shape_rank=args.shape_rank)
    dt = time.perf_counter() - t0
    doc = {"command": "fit", "input": str(args.input), "output": str(args.output), "seed": args.seed, "fit_s": dt}
    try:
        doc.update(evaluate(obj, f, image_size=None if args.no_image else args.image_size))
    except (FhmError, OSError) as exc:  # its scratch files are no business of the user's: name IN and OUT
        why = exc.message if isinstance(exc, FhmError) else (exc.strerror or str(exc))
        raise FhmError(f"evaluating the fit failed: {why}; nothing was written to {args.output}",
                       file=args.input) from None
    text = json.dumps(doc, indent=2) + "\n" if args.json else None
    io.save(f.groom, args.output)  # atomic, and an error names OUT
    if args.json:
        with atomic_path(args.json, FhmError) as tmp:
            tmp.write_text(text)
    if not getattr(args, "quiet", False):
        sys.stdout.write(_summary(doc))
    return 0
