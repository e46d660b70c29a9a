"""The file formats fhm reads and writes: one registry for dispatch, error messages and help texts.

>>> from fhm.io.formats import FORMATS, describe, format_for
>>> format_for("ponytail.tfx").label
'TressFX 3/4'
>>> describe("read")
'.usda, .usdc, .usd (USD), .hair (cyHair), .tfx (TressFX 3/4)'
>>> [f.name for f in FORMATS]
['usd', 'cyhair', 'tfx']

:func:`fhm.io.load` and :func:`fhm.io.save` dispatch through :func:`format_for`, so an unknown
suffix gives one :class:`~fhm.errors.FileFormatError` naming the file and listing every suffix
of the mode. Importing this module is cheap (no pxr, no numpy): each reader and writer imports
its module when it is called, so ``fhm --help`` can build its text from here.

Modes of :func:`format_for`, :func:`supported`, :func:`suffixes` and :func:`describe`:

``"read"``
    formats :func:`fhm.io.load` reads.
``"write"``
    formats :func:`fhm.io.save` writes (with ``obj``: those that can hold that Groom, Strands or
    Animation).
``"stage"``
    formats that open as a USD stage (:func:`fhm.io.open_stage`).
``"pipeline"``
    formats of a pipeline file (what usd_exporters writes and ``fhm export --check`` lints): USD.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..errors import FileFormatError, ValidationError

__all__ = ["Format", "FORMATS", "USD", "CYHAIR", "TFX", "KINDS", "MODES", "OPTIONS", "UNITS", "PLAUSIBLE_LENGTH",
           "format_for", "supported", "suffixes", "describe", "formats_with", "kind_of", "lookup", "unit_scale",
           "check_plausible"]

KINDS = ("Groom", "Strands", "Animation")
"""What fhm objects a format can hold (:attr:`Format.writes`)."""

MODES = ("read", "write", "stage", "pipeline")
"""The modes of :func:`format_for` (module notes)."""

OPTIONS = {
    "scale": "multiply coordinates and widths by this on reading (for a format that records no units)",
    "z_up": "turn Z-up coordinates into fhm's Y-up on reading (for a format that records no up axis)",
    "samples_per_segment": "polyline points per segment of a cubic curve (bezier, bspline, catmullRom) on reading",
    "units": "the length unit of a format that records none: 'm', 'cm' or 'mm' (UNITS); widths stay in real units",
    "strict": "refuse the whole file when one curves prim cannot be read (default: skip it with a warning)",
    "allow_missing": "read a stage whose sublayers, references or payloads are missing, with a warning (default: an error)",
}
"""Reader options beyond ``convert_units`` (which every reader takes), by name (:attr:`Format.options`)."""

UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
"""Metres per unit of the ``units`` option (``fhm import --units``)."""

PLAUSIBLE_LENGTH = (0.01, 2.0)
"""Mean hair length (metres) outside which a unit-less file's result draws a warning naming ``--units``."""


@dataclass(frozen=True)
class Format:
    """One file format.

    name : short id ("usd", "cyhair", "tfx")
    label : what users call it, in messages ("USD", "cyHair", "TressFX 3/4")
    suffixes : lower-case, with the dot; the first is the usual one
    description : one line for help texts
    units : what fhm knows of the file's units and up axis
    reader : ``reader(path, *, convert_units, **options) -> Groom | Strands | Animation``, or None
    writer : ``writer(obj, path) -> Path`` (atomic), or None (read only)
    writes : the kinds (:data:`KINDS`) ``writer`` can write
    options : reader options it takes (keys of :data:`OPTIONS`)
    stage : opens as a USD stage (a pipeline file can be in this format)
    widths : the files hold hair widths (False: every hair gets fhm's default diameter, which a
        change of scale leaves alone)
    """

    name: str
    label: str
    suffixes: tuple[str, ...]
    description: str
    units: str
    reader: Callable[..., object] | None = None
    writer: Callable[[object, Path], Path] | None = None
    writes: tuple[str, ...] = ()
    options: tuple[str, ...] = ()
    stage: bool = False
    widths: bool = True

    def __post_init__(self) -> None:
        for s in self.suffixes:
            if not s.startswith(".") or s != s.lower():
                raise ValueError(f"format {self.name}: suffix {s!r} must be lower case and start with '.'")
        unknown = (set(self.writes) - set(KINDS)) | (set(self.options) - set(OPTIONS))
        if unknown:
            raise ValueError(f"format {self.name}: unknown kinds or options {sorted(unknown)}")
        if bool(self.writes) != (self.writer is not None):
            raise ValueError(f"format {self.name}: a writer needs the kinds it writes, and only a writer has them")

    @property
    def reads(self) -> bool:
        return self.reader is not None

    def accepts(self, option: str) -> bool:
        """Whether the reader takes ``option`` (a key of :data:`OPTIONS`)."""
        return option in self.options

    def can_write(self, obj=None) -> bool:
        """Whether this format writes ``obj`` (an object or a kind name; None: anything at all)."""
        if self.writer is None:
            return False
        return obj is None or _kind(obj) in self.writes

    def listing(self, kinds: bool = False) -> str:
        """``".usda, .usdc, .usd (USD)"``; with ``kinds``, a format writing only some kinds says which."""
        note = self.label
        if kinds and set(self.writes) != set(KINDS):
            note += f", {' or '.join(self.writes)} only"
        return f"{', '.join(self.suffixes)} ({note})"

    def check_option(self, option: str, *, flag: str | None = None, file: str | os.PathLike | None = None) -> None:
        """Raise FileFormatError (naming ``file``) unless the reader takes ``option``; ``flag`` names it (--z-up)."""
        if self.accepts(option):
            return
        takers = formats_with(option)
        where = ", ".join(f.listing() for f in takers) if takers else "no"
        why = {"scale": f"; the units and axes of {self.label} files are known ({self.units})",
               "z_up": f"; the units and axes of {self.label} files are known ({self.units})",
               "units": f"; {self.label} files record their units ({self.units})",
               "samples_per_segment": f"; {self.label} files hold no cubic curves"}.get(
                   option, f"; it is about USD stages, and {self.label} files are not USD")
        raise FileFormatError(f"{flag or option} applies to {where} files only{why}",
                              file=None if file is None else str(file))

    def read(self, path: str | os.PathLike, *, convert_units: bool = True, **options):
        """Read ``path`` with this format's reader (see :func:`fhm.io.load`); ``options`` from :data:`OPTIONS`."""
        if self.reader is None:
            raise FileFormatError(f"fhm does not read {self.label} files", file=str(path))
        for option in options:
            self.check_option(option, file=path)
        return self.reader(path, convert_units=convert_units, **options)

    def write(self, obj, path: str | os.PathLike) -> Path:
        """Write ``obj`` to ``path`` atomically with this format's writer; returns the path."""
        path = Path(path)
        _check_writes(self, obj, path)
        return self.writer(obj, path)


# --------------------------------------------------------------------------------------------
# readers and writers (lazy: each imports its module when called)
# --------------------------------------------------------------------------------------------
def _read_usd(path, *, convert_units: bool = True, samples_per_segment: int | None = None, strict: bool = False,
              allow_missing: bool = False):
    from ._diagnostics import collected
    from .usd import open_stage, read_stage

    with collected(str(path)):
        return read_stage(open_stage(path), source=str(path), convert_units=convert_units,
                          samples_per_segment=samples_per_segment, strict=strict, allow_missing=allow_missing)


def unit_scale(units: str | None, default: str, *, file=None) -> float:
    """Metres per unit of ``units`` (None: ``default``); FileFormatError for a unit not in :data:`UNITS`."""
    units = default if units is None else units
    if units not in UNITS:
        raise FileFormatError(f"unknown units {units!r}: give one of {', '.join(UNITS)}",
                              file=None if file is None else str(file))
    return UNITS[units]


def check_plausible(strands, path, units: str, *, flag: str = "--units") -> None:
    """Warn (FhmWarning) when the mean hair length of ``strands`` read from a unit-less file in
    ``units`` is outside :data:`PLAUSIBLE_LENGTH`, naming the unit that would make it plausible."""
    import warnings

    import numpy as np

    from ..errors import FhmWarning

    seg = np.linalg.norm(np.diff(strands.flat_points.astype(np.float64), axis=0), axis=1)
    seg[strands.offsets[1:-1] - 1] = 0.0  # the jumps from one hair's tip to the next hair's root
    mean = float(seg.sum() / strands.n_strands)
    low, high = PLAUSIBLE_LENGTH
    if low <= mean <= high:
        return
    here = UNITS[units]
    fits = [u for u, m in UNITS.items() if low <= mean / here * m <= high and u != units]
    hint = (f"give {flag} {fits[0]} if the file is in {dict(m='metres', cm='centimetres', mm='millimetres')[fits[0]]}"
            if fits else "give --scale to rescale it")
    warnings.warn(FhmWarning(f"{path}: read in {units}, the mean hair length is {mean:.3g} m, implausible for hair "
                             f"(expected {low:g}-{high:g} m): {hint}"), stacklevel=3)


def _write_usd(obj, path: Path) -> Path:
    from .usd import export_layer, write_stage

    stage = write_stage(obj)  # keep the stage alive: its root layer is only a weak handle
    export_layer(stage.GetRootLayer(), path)
    return path


def _read_cyhair(path, *, convert_units: bool = True, scale: float | None = None, z_up: bool = False,
                 units: str | None = None):
    from .cyhair import read_hair

    unit = unit_scale(units, "m", file=path) if convert_units else 1.0
    strands = read_hair(path, scale=unit * (1.0 if scale is None else scale), z_up=z_up)
    if convert_units and scale is None:
        check_plausible(strands, path, units or "m")
    return strands


def _write_cyhair(obj, path: Path) -> Path:
    from .cyhair import write_hair

    return write_hair(obj, path)


def _read_tfx(path, *, convert_units: bool = True, units: str | None = None, scale: float | None = None):
    from .tfx import read_tfx

    unit = unit_scale(units, "cm", file=path) if convert_units else 1.0
    strands = read_tfx(path, scale=unit * (1.0 if scale is None else scale))  # no widths in the file: default kept
    if convert_units and scale is None:
        check_plausible(strands, path, units or "cm")
    return strands


USD = Format("usd", "USD", (".usda", ".usdc", ".usd"),
             "Universal Scene Description: fhm's native files (.usda text, .usdc/.usd crate) and any BasisCurves",
             "metersPerUnit and upAxis of the stage", _read_usd, _write_usd, KINDS,
             options=("samples_per_segment", "strict", "allow_missing"),
             stage=True)
CYHAIR = Format("cyhair", "cyHair", (".hair",), "Cem Yuksel's binary hair format",
                "none recorded: read as metres unless --units says otherwise", _read_cyhair, _write_cyhair, ("Strands",),
                ("scale", "z_up", "units"))
TFX = Format("tfx", "TressFX 3/4", (".tfx",), "AMD TressFX guide hair, versions 3 and 4 (read only)",
             "none recorded: read as centimetres (TressFX's convention) unless --units says otherwise, Y up",
             _read_tfx, options=("units", "scale"), widths=False)

FORMATS: tuple[Format, ...] = (USD, CYHAIR, TFX)
"""Every format fhm knows, in the order messages list them."""

_BY_SUFFIX = {s: f for f in FORMATS for s in f.suffixes}
assert len(_BY_SUFFIX) == sum(len(f.suffixes) for f in FORMATS), "a suffix belongs to two formats"


# --------------------------------------------------------------------------------------------
# look-ups
# --------------------------------------------------------------------------------------------
def _kind(obj) -> str | None:
    if isinstance(obj, str):
        return obj if obj in KINDS else None
    from ..model import Animation, Groom, Strands

    for cls in (Animation, Groom, Strands):
        if isinstance(obj, cls):
            return cls.__name__
    return None


def kind_of(obj) -> str | None:
    """``"Groom"``, ``"Strands"`` or ``"Animation"`` for such an object (or kind name), else None."""
    return _kind(obj)


def _check_mode(mode: str) -> None:
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")


def supported(mode: str = "read", obj=None) -> tuple[Format, ...]:
    """The formats of ``mode`` (module notes); for "write", with ``obj`` (object or kind name), those that hold it."""
    _check_mode(mode)
    if mode == "read":
        return tuple(f for f in FORMATS if f.reads)
    if mode == "write":
        return tuple(f for f in FORMATS if f.can_write(obj))
    return tuple(f for f in FORMATS if f.stage)


def suffixes(mode: str = "read", obj=None) -> tuple[str, ...]:
    """Every suffix of :func:`supported` ``(mode, obj)``, in registry order."""
    return tuple(s for f in supported(mode, obj) for s in f.suffixes)


def describe(mode: str = "read", obj=None) -> str:
    """``".usda, .usdc, .usd (USD), .hair (cyHair), .tfx (TressFX 3/4)"``: :func:`supported` for messages and help."""
    return ", ".join(f.listing(kinds=mode == "write" and obj is None) for f in supported(mode, obj))


def formats_with(option: str) -> tuple[Format, ...]:
    """The formats whose reader takes ``option`` (a key of :data:`OPTIONS`)."""
    return tuple(f for f in FORMATS if f.accepts(option))


def lookup(path: str | os.PathLike) -> Format | None:
    """The format of ``path`` by its suffix (case-insensitive), whatever the mode; None when unknown."""
    return _BY_SUFFIX.get(Path(path).suffix.lower())


def _quoted(path: Path) -> str:
    return f"'{path.suffix}'" if path.suffix else "(no suffix)"


def _cannot_save(path: Path, fmt: Format | None) -> str:
    read_only = f"fhm reads {fmt.label} but does not write it; " if fmt is not None else ""
    return f"cannot save as {_quoted(path)}: {read_only}fhm writes {describe('write')}"


def _check_writes(fmt: Format, obj, path: Path) -> None:
    kind = _kind(obj)
    if kind is None:
        raise ValidationError(f"can only save a {', '.join(KINDS[:-1])} or {KINDS[-1]}, got {type(obj).__name__}",
                              file=str(path))
    if fmt.writer is None:
        raise FileFormatError(_cannot_save(path, fmt), file=str(path))
    if kind not in fmt.writes:
        a = "an" if kind[0] in "AEIOU" else "a"
        raise FileFormatError(f"cannot save {a} {kind} as {_quoted(path)}: {fmt.label} files hold "
                              f"{' or '.join(fmt.writes)} only; fhm writes {a} {kind} as {describe('write', kind)}",
                              file=str(path))


def format_for(path: str | os.PathLike, mode: str = "read", obj=None) -> Format:
    """The format of ``path`` for ``mode`` (module notes), by its suffix (case-insensitive).

    With ``mode="write"`` and ``obj`` (a Groom, Strands or Animation, or its kind name), the format
    must also be able to hold it.

    Raises
    ------
    FileFormatError
        Naming the file, with one message listing every suffix supported for ``mode``.
    ValidationError
        ``mode="write"`` and ``obj`` is not a Groom, Strands or Animation.
    """
    _check_mode(mode)
    path = Path(path)
    fmt = lookup(path)
    if fmt is not None and fmt in supported(mode):
        if mode == "write" and obj is not None:
            _check_writes(fmt, obj, path)
        return fmt
    q = _quoted(path)
    if mode == "read":
        message = f"unsupported file type {q}: fhm reads {describe('read')}"
    elif mode == "write":
        message = _cannot_save(path, fmt)
    elif mode == "stage":
        message = f"unsupported file type {q}: fhm opens {describe('stage')} files as USD stages"
        if fmt is not None:
            message += f"; read {fmt.label} files with fhm.io.load"
    else:
        message = f"cannot check {q}: a pipeline file must be USD ({', '.join(suffixes('pipeline'))})"
        if fmt is not None:
            message += (f"; a {fmt.label} file is fhm input: make a pipeline file from it with "
                        f"`fhm export {path.name} -o OUT{suffixes('pipeline')[0]}`")
    raise FileFormatError(message, file=str(path))
