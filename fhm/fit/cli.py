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

On a terminal, and unless ``-q``, its stages show as one progress line on stderr (tqdm, as ``fhm animate``
and ``fhm render --frames`` show theirs): resampling, k-means (each Lloyd iteration), bundles, shape modes
(``--shape-rank``), storage and geometric error, image error (unless ``--no-image``), writing. It changes
none of the outputs.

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


def stages(args) -> list[str]:
    """The stages ``fhm fit`` shows in its progress line for ``args``, in order."""
    from .fitting import FIT_STAGES

    fitting = [s for s in FIT_STAGES if s != "shape modes" or args.shape_rank]
    return fitting + ["storage and geometric error"] + ([] if args.no_image else ["image error"]) + ["writing"]


class _Progress:
    """The stages of ``fhm fit`` as one tqdm line on stderr: ``fitting: 1/7 stages [00:03, k-means,
    iteration 4/30]``. Like ``fhm animate``'s bar it shows only on a terminal (``disable=None``), and never
    with ``-q``. Called as ``progress(stage)`` when a stage begins (the stages before it are done), and
    ``progress(stage, i)`` for the i-th step of one (k-means iterations). While it is shown, a daemon thread
    redraws it every :data:`TICK` seconds, so the elapsed time keeps counting through a long stage (the
    geometric error of a large input: one numba kernel, which releases the GIL)."""

    TICK = 1.0

    def __init__(self, bar, names: list[str]):
        import threading

        self.bar, self.names = bar, names
        self._stop = threading.Event()
        self._ticker = None if bar.disable else threading.Thread(target=self._tick, name="fhm-fit-progress",
                                                                 daemon=True)

    def _tick(self) -> None:
        while not self._stop.wait(self.TICK):
            self.bar.refresh()

    def __enter__(self):
        if self._ticker is not None:
            self._ticker.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        if self._ticker is not None:
            self._ticker.join()

    def __call__(self, stage: str, done: int | None = None) -> None:
        from .fitting import ITERATIONS

        index = self.names.index(stage)
        self.bar.set_postfix_str(stage if done is None else f"{stage}, iteration {done}/{ITERATIONS}", refresh=False)
        if index > self.bar.n:
            self.bar.update(index - self.bar.n)
        self.bar.refresh()

    def finish(self) -> None:
        self.bar.set_postfix_str("done", refresh=False)
        self.bar.update(self.bar.total - self.bar.n)


def run(args) -> int:
    """Run ``fhm fit``; raises :class:`fhm.errors.FhmError` on bad input.

    Every argument is checked before the input is read; the fit and its evaluation run before
    anything is written; then OUT and the ``--json`` report are written, each atomically (a temp
    file renamed over the path), so a failure leaves neither behind.
    """
    from tqdm import tqdm

    from .. import io
    from .._files import atomic_path
    from ..generate import expand_points
    from ..io.formats import format_for
    from ..model import Strands, limits
    from .fitting import fit_details
    from .metrics import evaluate, image_error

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
    names = stages(args)
    with tqdm(total=len(names), desc="fitting", unit="stage", disable=getattr(args, "quiet", False) or None,
              bar_format="{desc}: {n_fmt}/{total_fmt} stages [{elapsed}{postfix}]") as bar, \
            _Progress(bar, names) as progress:
        t0 = time.perf_counter()
        f = fit_details(obj, args.bundles, seed=args.seed, points=args.points, shape_rank=args.shape_rank,
                        progress=progress)
        dt = time.perf_counter() - t0
        doc = {"command": "fit", "input": str(args.input), "output": str(args.output), "seed": args.seed,
               "fit_s": dt}
        try:  # evaluate(obj, f, image_size=...), with the image error as a stage of its own
            progress("storage and geometric error")
            doc.update(evaluate(obj, f, image_size=None))
            if not args.no_image:
                progress("image error")
                doc["image"] = image_error(obj, f.groom, size=args.image_size,
                                           reconstruction=expand_points(f.groom, space="object"))
        except (FhmError, OSError) as exc:  # its scratch files are no business of the user's: name IN and OUT
            why = exc.message if isinstance(exc, FhmError) else (exc.strerror or str(exc))
            raise FhmError(f"evaluating the fit failed: {why}; nothing was written to {args.output}",
                           file=args.input) from None
        text = json.dumps(doc, indent=2) + "\n" if args.json else None
        progress("writing")
        io.save(f.groom, args.output)  # atomic, and an error names OUT
        if args.json:
            with atomic_path(args.json, FhmError) as tmp:
                tmp.write_text(text)
        progress.finish()
    if not getattr(args, "quiet", False):
        sys.stdout.write(_summary(doc))
    return 0
