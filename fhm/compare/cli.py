"""``fhm compare``: arguments and command (wired into :mod:`fhm.cli`).

``fhm compare IN... [--budget RATIO ...] [--splits N] [--json OUT] [--image-size N]
[--representation NAME ...] [--seed S]`` runs the comparison protocol
(:func:`fhm.compare.protocol.compare`) on each input and prints one table per input; ``--json``
writes::

    {"command": "compare", "budgets": [...], "splits": N, "seed": S, "image_size": N, "representations": null,
     "inputs": [{"input", "strands", "splits",
                 "floor": {"relative_mean", "relative_p95", "relative_emd", "ssim", "flip", "spread"},
                 "rows": [{"representation", "budget_ratio", "values", "bytes", "bytes_ratio",
                           "relative_mean", "relative_p95", "relative_emd", "ssim", "flip",
                           "mean_ratio", "p95_ratio", "emd_ratio", "over_budget", "parameters",
                           "spread": {metric: [min, max]}}, ...]}, ...]}

every number the mean over the splits (``spread``: their min and max).
"""

from __future__ import annotations

import argparse
import json
import sys

from ..errors import FhmError

REPRESENTATION_CHOICES = ("quantized", "interpolated", "fractional", "fractional-shape")
"""The names of :data:`fhm.compare.representations.REPRESENTATIONS` (here so that --help loads nothing heavy;
a test checks they agree)."""

MAX_SPLITS = 20


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``fhm compare`` to ``parser``."""
    parser.add_argument("inputs", nargs="+", metavar="IN", help="real hair: .tfx, .hair, strands .usd/.usda/.usdc")
    parser.add_argument("--budget", type=float, action="append", metavar="RATIO",
                        help="a budget: float32 .usdc bytes / stored bytes (repeatable; default 5 20 50 200)")
    parser.add_argument("--splits", type=int, default=2, help="random A/B splits per input (default 2)")
    parser.add_argument("--representation", action="append", choices=REPRESENTATION_CHOICES, metavar="NAME",
                        help=f"only these ({', '.join(REPRESENTATION_CHOICES)}; repeatable; default all)")
    parser.add_argument("--image-size", type=int, default=128,
                        help="render size of SSIM and FLIP (default 128; 0 skips the image metrics)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the splits and the fits (default 0)")
    parser.add_argument("--json", metavar="OUT.json", help="write the study as JSON")


def run(args) -> int:
    """Run ``fhm compare``; raises :class:`fhm.errors.FhmError` on bad input (checked before any work)."""
    import math

    from ..fit.cli import _check_output
    from .protocol import DEFAULT_BUDGETS, table

    budgets = args.budget or list(DEFAULT_BUDGETS)
    for b in budgets:
        if not math.isfinite(b) or not 1 <= b <= 10_000:
            raise FhmError(f"--budget must be a ratio in [1, 10000], got {b}")
    if not 1 <= args.splits <= MAX_SPLITS:
        raise FhmError(f"--splits must be in [1, {MAX_SPLITS}], got {args.splits}")
    if args.image_size and not 16 <= args.image_size <= 2048:
        raise FhmError(f"--image-size must be 0 or in [16, 2048], got {args.image_size}")
    if args.seed < 0:
        raise FhmError(f"--seed must be >= 0, got {args.seed}")
    if args.json is not None:
        _check_output(args.json, "--json")
    for path in args.inputs:
        load_hair(path)  # every input is checked before the study starts
    quiet = getattr(args, "quiet", False)

    def progress(text: str) -> None:
        if not quiet:
            sys.stderr.write(text + "\n")

    options = dict(budgets=budgets, splits=args.splits, representations=args.representation,
                   image_size=args.image_size, seed=args.seed)
    docs = []
    for path in args.inputs:
        docs.append(compare_one(path, options, progress))
        if not quiet:
            sys.stdout.write(table(docs[-1]) + "\n\n")
    if args.json:
        write_study(document(docs, options), args.json)
        if not quiet:
            sys.stdout.write(f"wrote {args.json}\n")
    return 0


def load_hair(path: str):
    """The Strands of ``path``, or an FhmError naming it (a groom, or fewer than 4 strands)."""
    from .. import io
    from ..model import Strands

    obj = io.load(path)
    if not isinstance(obj, Strands):
        raise FhmError(f"holds a {type(obj).__name__}, not explicit hair; compare needs strands "
                       "(fhm expand or fhm import makes them)", file=path)
    if obj.n_strands < 4:
        raise FhmError(f"has {obj.n_strands} strands; the study splits the hair in halves and needs at least 4",
                       file=path)
    return obj


def compare_one(path: str, options: dict, progress=None) -> dict:
    """The protocol on one input file (``options``: the keyword arguments of :func:`fhm.compare.compare`);
    its ``input`` is ``path`` as given. A task of its own when the report runs the study on a cluster."""
    from .protocol import compare

    return compare(load_hair(path), name=str(path), progress=progress, **options)


def document(docs: list[dict], options: dict) -> dict:
    """The ``--json`` document of a study (module notes)."""
    return {"command": "compare", "budgets": list(options["budgets"]), "splits": options["splits"],
            "seed": options["seed"], "image_size": options["image_size"],
            "representations": options.get("representations"), "inputs": docs}


def write_study(doc: dict, path) -> None:
    """Write a study document as JSON, atomically (an FhmError naming ``path`` on failure)."""
    from .._files import atomic_path

    text = json.dumps(doc, indent=2) + "\n"
    with atomic_path(path, FhmError) as tmp:
        tmp.write_text(text)
