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


def run(args) -> int:
    """Run ``fhm fit``; raises :class:`fhm.errors.FhmError` on bad input."""
    from .. import io
    from ..model import Strands
    from .fitting import fit_details
    from .metrics import evaluate

    if args.bundles < 1:
        raise FhmError(f"--bundles must be >= 1, got {args.bundles}")
    if args.points is not None and args.points < 2:
        raise FhmError(f"--points must be >= 2, got {args.points}")
    if not args.no_image and not 8 <= args.image_size <= 4096:
        raise FhmError(f"--image-size must be in [8, 4096], got {args.image_size}")
    obj = io.load(args.input)
    if not isinstance(obj, Strands):
        raise FhmError(f"holds a {type(obj).__name__}, not explicit hair; fit needs strands "
                       "(fhm expand or fhm import makes them)", file=args.input)
    t0 = time.perf_counter()
    f = fit_details(obj, args.bundles, seed=args.seed, points=args.points)
    dt = time.perf_counter() - t0
    io.save(f.groom, args.output)
    doc = {"command": "fit", "input": str(args.input), "output": str(args.output), "seed": args.seed, "fit_s": dt}
    doc.update(evaluate(obj, f, image_size=None if args.no_image else args.image_size))
    sys.stdout.write(_summary(doc))
    if args.json:
        from pathlib import Path

        Path(args.json).write_text(json.dumps(doc, indent=2) + "\n")
    return 0
