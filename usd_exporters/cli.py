"""``fhm export``: argument parser and runner, wired into :mod:`fhm.cli` by the lead.

Exit status of :func:`run`: 0 written (and, with ``--check``, no error findings); 1 the check
found errors (the file was still written); bad input raises :class:`fhm.errors.FhmError`, which
``fhm`` prints as ``error: ...`` with status 2. Like linters, 1 means "ran fine, the file fails".
"""

from __future__ import annotations

import sys

from fhm.errors import FhmError

TARGET_NAMES = ("generic", "blender", "houdini", "unreal")
"""The ``--target`` choices (the keys of :data:`usd_exporters.targets.TARGETS`; spelled here so
that building the parser does not import pxr)."""

_TARGET_HELP = ("generic: usdview/renderers, metres, Y up, guides prim purpose = \"guide\" (Blender skips it: use "
                "blender there); blender: metres, Z up; houdini: metres, Y up, rest on the guides, head as skin; "
                "unreal: centimetres, GroomAPI, groom_* primvars (default generic; with --check and no -o, the "
                "target the file records)")


def add_arguments(parser) -> None:
    """Add ``fhm export``'s arguments to ``parser`` (an argparse (sub)parser)."""
    parser.add_argument("input", metavar="IN", help="groom or strands file (.usda/.usdc/.usd, .hair, .tfx); "
                        "with --check and no -o: the pipeline file to lint")
    parser.add_argument("-o", "--output", metavar="OUT", help="output .usda, .usdc or .usd")
    parser.add_argument("--target", choices=TARGET_NAMES, default=None, help=_TARGET_HELP)
    parser.add_argument("--check", action="store_true",
                        help="lint the written file (or IN, without -o) against the target's rules; "
                             "exit 1 when there are errors")
    parser.add_argument("--space", choices=("object", "screen"), default="object",
                        help="expansion space of a groom (default object: view-independent)")
    parser.add_argument("--no-head", action="store_true", help="leave the head mesh out")


def _print_findings(findings, quiet: bool) -> None:
    for f in findings:
        if quiet and f.severity != "error":
            continue
        sys.stdout.write(f"{f}\n")


def run(args) -> int:
    """Run ``fhm export`` with parsed ``args``; returns the exit status (see module notes)."""
    from . import check, errors, export

    quiet = getattr(args, "quiet", False)
    if args.output is None:
        if not args.check:
            raise FhmError("-o OUT is required (or give --check to lint IN itself)")
        target = args.target or recorded_target(args.input)
        findings = check(args.input, args.target)  # None: the recorded target, as the Python check reads it
    else:
        import fhm.io

        target = args.target or "generic"
        obj = fhm.io.load(args.input)
        export(obj, args.output, target, space=args.space, head=not args.no_head)
        if not quiet:
            sys.stdout.write(f"wrote {args.output} for {target}: {_summary(obj)}\n")
        if not args.check:
            return 0
        findings = check(args.output, target)
    _print_findings(findings, quiet)
    bad = errors(findings)
    if not quiet:
        sys.stdout.write(f"check ({target}): {len(bad)} errors, {len(findings) - len(bad)} warnings\n")
    return 1 if bad else 0


def recorded_target(path) -> str:
    """The target a pipeline file records (``fhm:exportTarget``), as :func:`usd_exporters.check` reads it
    when given none; "generic" for a file that records none."""
    from fhm.io._diagnostics import collected
    from fhm.io.formats import format_for
    from fhm.io.usd import open_stage

    from . import targets as T

    format_for(path, "pipeline")
    with collected(str(path)):
        data = open_stage(path).GetRootLayer().customLayerData
    return str(data.get(T.TARGET_KEY, "generic")) if isinstance(data, dict) else "generic"


def _summary(obj) -> str:
    from fhm.model import Animation, Groom

    if isinstance(obj, Animation):
        return f"{obj.n_frames} frames of {_summary(obj.groom)}"
    if isinstance(obj, Groom):
        return f"{obj.total_hairs:,} hairs from {obj.n_bundles:,} bundle{'' if obj.n_bundles == 1 else 's'}"
    return f"{obj.n_strands:,} hairs"
