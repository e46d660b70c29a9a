"""Evaluation of USD BasisCurves (linear and cubic bezier/bspline/catmullRom) to polylines.

Pure numpy (no ``pxr``): the readers give it the authored ``type``/``basis``/``wrap`` tokens, the
``curveVertexCounts`` and the ``points``, and get back the polylines fhm works with, plus an
:class:`Evaluation` that maps primvars and widths of any USD interpolation onto the same polyline
points.

The rules are those of the UsdGeomBasisCurves schema documentation (``usdGeom/basisCurves.h``):

* Segment indexing. A cubic segment is defined by four vertices; the next segment starts
  ``vstep`` vertices later (bezier 3, bspline 1, catmullRom 1). A linear segment is two vertices.
* ``periodic``: "at least one of the curve's initial vertices are repeated to close the curve. For
  cubic curves, the number of vertices repeated is '4 - vstep'. For linear curves, only one vertex
  is repeated". Segments: linear ``n``, cubic ``n / vstep``.
* ``pinned``: "a special case of nonperiodic curves that only affects the behavior of cubic Bspline
  and Catmull-Rom curves": phantom points ``P[-1] = 2 P[0] - P[1]`` and ``P[n] = 2 P[n-1] - P[n-2]``
  are added, so the curve begins at ``P[0]`` and ends at ``P[n-1]``; ``n - 1`` segments, at least 2
  vertices. For linear and bezier curves ``pinned`` is ``nonperiodic``.
* Primvar sizes: ``constant`` 1, ``uniform`` one per curve, ``vertex`` one per vertex (interpolated
  with the curve's basis), ``varying`` one per segment end (``segments + 1`` per nonperiodic or pinned
  curve, ``segments`` per periodic one; interpolated linearly in the segment parameter).
  ``faceVarying`` is treated as ``varying`` (curves have no faces).

Basis matrices act on the power basis ``[t^3, t^2, t, 1]`` (``P(t) = T(t) M [P0 P1 P2 P3]^T``)::

    bezier      [[-1, 3, -3, 1], [3, -6, 3, 0], [-3, 3, 0, 0], [1, 0, 0, 0]]
    bspline     [[-1, 3, -3, 1], [3, -6, 3, 0], [-3, 0, 3, 0], [1, 4, 1, 0]] / 6
    catmullRom  [[-1, 3, -3, 1], [2, -5, 4, -1], [-1, 0, 1, 0], [0, 2, 0, 0]] / 2

>>> import numpy as np
>>> pts = np.array([[0, 0, 0], [1, 2, 0], [3, 2, 0], [4, 0, 0]], float)
>>> poly, counts, ev = evaluate(pts, [4], type="cubic", basis="bezier", samples_per_segment=2)
>>> poly.tolist(), counts.tolist()
([[0.0, 0.0, 0.0], [2.0, 1.5, 0.0], [4.0, 0.0, 0.0]], [3])
>>> ev.interpolate(np.array([1.0, 3.0]), "varying").tolist()
[1.0, 2.0, 3.0]
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import LimitError, ValidationError
from ..model import limits
from ..model._validate import as_array, check_finite, first_index

__all__ = [
    "TYPES",
    "BASES",
    "WRAPS",
    "INTERPOLATIONS",
    "VSTEP",
    "BASIS_MATRICES",
    "DEFAULT_SAMPLES",
    "MAX_SAMPLES",
    "segment_counts",
    "varying_size",
    "Repair",
    "repair",
    "evaluate",
    "Evaluation",
]

TYPES = ("linear", "cubic")
"""Values of the ``type`` token."""

BASES = ("bezier", "bspline", "catmullRom")
"""Values of the ``basis`` token (used by cubic curves only; the schema ignores it for linear ones)."""

WRAPS = ("nonperiodic", "periodic", "pinned")
"""Values of the ``wrap`` token."""

INTERPOLATIONS = ("constant", "uniform", "varying", "vertex", "faceVarying")
"""Primvar interpolations :meth:`Evaluation.interpolate` accepts."""

VSTEP = {"bezier": 3, "bspline": 1, "catmullRom": 1}
"""Vertices from one cubic segment's first vertex to the next one's (schema table "Segment Indexing")."""

BASIS_MATRICES = {
    "bezier": np.array([[-1, 3, -3, 1], [3, -6, 3, 0], [-3, 3, 0, 0], [1, 0, 0, 0]], dtype=np.float64),
    "bspline": np.array([[-1, 3, -3, 1], [3, -6, 3, 0], [-3, 0, 3, 0], [1, 4, 1, 0]], dtype=np.float64) / 6.0,
    "catmullRom": np.array([[-1, 3, -3, 1], [2, -5, 4, -1], [-1, 0, 1, 0], [0, 2, 0, 0]], dtype=np.float64) / 2.0,
}
"""4x4 basis matrices acting on the power basis ``[t^3, t^2, t, 1]`` (row vector on the left)."""

DEFAULT_SAMPLES = 8
"""Polyline points per cubic segment: the segment is sampled at ``t = j / s``, ``j = 0 .. s-1`` (its
end point, ``t = 1``, is the next segment's first sample, or the curve's final point)."""

MAX_SAMPLES = 64
"""Largest accepted ``samples_per_segment``."""


# --------------------------------------------------------------------------------------------
# tokens and topology
# --------------------------------------------------------------------------------------------
def _check_tokens(type: str, basis: str, wrap: str) -> tuple[str, str, str]:
    """Validated tokens, with ``pinned`` reduced to ``nonperiodic`` where the schema says it changes nothing."""
    for name, value, valid in (("type", type, TYPES), ("wrap", wrap, WRAPS)):
        if not isinstance(value, str) or value not in valid:
            raise ValidationError(f"unknown {name} {value!r}; valid: {', '.join(valid)}", attribute=name)
    if type == "cubic" and (not isinstance(basis, str) or basis not in BASES):
        raise ValidationError(f"unknown basis {basis!r}; valid: {', '.join(BASES)}", attribute="basis")
    if type == "linear":
        basis = "linear"  # the schema ignores the basis of linear curves
    if wrap == "pinned" and basis not in ("bspline", "catmullRom"):
        wrap = "nonperiodic"  # pinned "only affects the behavior of cubic Bspline and Catmull-Rom curves"
    return type, basis, wrap


def _check_counts(counts) -> np.ndarray:
    counts = as_array("curveVertexCounts", counts, np.int64, (None,), kind="i")
    if len(counts) > limits.MAX_HAIRS:
        raise LimitError(f"{len(counts)} curves exceed the limit of {limits.MAX_HAIRS} (fhm.model.limits.MAX_HAIRS)",
                         attribute="curveVertexCounts")
    big = counts > limits.MAX_POINTS
    if big.any():
        i = first_index(big)[0]
        raise LimitError(f"{counts[i]} vertices exceed the limit of {limits.MAX_POINTS} (fhm.model.limits.MAX_POINTS)",
                         attribute="curveVertexCounts", index=i)
    return counts


def _rule(type: str, basis: str, wrap: str) -> tuple[int, int, int, str]:
    """(minimum vertices, step, base, description): a count n is valid iff n >= minimum and (n - base) % step == 0."""
    if type == "linear":
        return (3, 1, 0, "at least 3") if wrap == "periodic" else (2, 1, 0, "at least 2")
    vstep = VSTEP[basis]
    if wrap == "pinned":
        return 2, 1, 0, "at least 2"
    if wrap == "periodic":
        if vstep == 1:
            return 3, 1, 0, "at least 3"
        return 3, vstep, 0, f"a positive multiple of {vstep} (3, 6, 9, ...)"
    if vstep == 1:
        return 4, 1, 0, "at least 4"
    return 4, vstep, 4, f"4 + {vstep}k (4, 7, 10, ...)"


def _segments(counts: np.ndarray, type: str, basis: str, wrap: str) -> np.ndarray:
    """Segments per curve of validated tokens (from :func:`_check_tokens`) and counts."""
    minimum, step, base, need = _rule(type, basis, wrap)
    bad = (counts < minimum) | ((counts - base) % step != 0)
    if bad.any():
        i = first_index(bad)[0]
        what = f"{wrap} {type}" if type == "linear" else f"{wrap} cubic {basis}"
        raise ValidationError(f"{counts[i]} vertices, but a {what} curve needs {need}",
                              attribute="curveVertexCounts", index=i)
    if type == "linear":
        return counts.copy() if wrap == "periodic" else counts - 1
    if wrap == "pinned":
        return counts - 1  # (n + 2 - 4) / 1 + 1 with the two phantom points
    if wrap == "periodic":
        return counts // VSTEP[basis]
    return (counts - 4) // VSTEP[basis] + 1


def _varying_counts(segments: np.ndarray, wrap: str) -> np.ndarray:
    return segments.copy() if wrap == "periodic" else segments + 1


def segment_counts(counts, type: str, basis: str = "bezier", wrap: str = "nonperiodic") -> np.ndarray:
    """Segments per curve, as ``UsdGeom.BasisCurves.ComputeSegmentCounts``.

    Parameters
    ----------
    counts
        ``curveVertexCounts``: vertices per curve (integers).
    type, basis, wrap
        The curves' tokens (see :data:`TYPES`, :data:`BASES`, :data:`WRAPS`). ``basis`` is ignored
        for linear curves, and ``pinned`` is ``nonperiodic`` except for cubic bspline and catmullRom.

    Returns
    -------
    numpy.ndarray
        (N,) int64: linear ``n - 1`` (periodic ``n``); cubic ``(n - 4) / vstep + 1`` (periodic
        ``n / vstep``, pinned ``n - 1``).

    Raises
    ------
    fhm.errors.ValidationError
        Unknown token, or a curve whose count is too small or does not fit the basis' vstep
        (``attribute 'curveVertexCounts'[i]``).
    fhm.errors.LimitError
        More curves than ``MAX_HAIRS`` or a count above ``MAX_POINTS``.

    Examples
    --------
    >>> segment_counts([4, 7, 10], "cubic", "bezier", "nonperiodic").tolist()
    [1, 2, 3]
    >>> segment_counts([5, 2], "cubic", "catmullRom", "pinned").tolist()
    [4, 1]
    >>> segment_counts([5], "cubic", "bezier", "nonperiodic")
    Traceback (most recent call last):
    ...
    fhm.errors.ValidationError: attribute 'curveVertexCounts'[0]: 5 vertices, but a nonperiodic cubic bezier curve needs 4 + 3k (4, 7, 10, ...)
    """
    type, basis, wrap = _check_tokens(type, basis, wrap)
    return _segments(_check_counts(counts), type, basis, wrap)


def varying_size(counts, type: str, basis: str = "bezier", wrap: str = "nonperiodic") -> int:
    """Values a ``varying`` (or ``faceVarying``) primvar of these curves needs.

    One per segment end, as the schema's table: ``segments + 1`` per nonperiodic or pinned curve,
    ``segments`` per periodic curve. For linear curves this is the vertex count.

    Note that pxr's ``ComputeVaryingDataSize`` (usd-core 26.11) disagrees with that table in two
    cases: it counts ``n + 1`` for a periodic linear curve, and ``(n - 4) / vstep + 2`` (the
    nonperiodic count) for a pinned cubic one. This function follows the schema documentation.

    >>> varying_size([4, 7, 10, 4, 7], "cubic", "bezier")  # [2, 3, 4, 2, 3]
    14
    >>> varying_size([6, 9, 6], "cubic", "bezier", "periodic")
    7
    >>> varying_size([7], "cubic", "bspline", "pinned")
    7
    """
    type, basis, wrap = _check_tokens(type, basis, wrap)
    segments = _segments(_check_counts(counts), type, basis, wrap)
    return int(_varying_counts(segments, wrap).sum())


class Repair:
    """How :func:`repair` reads curves whose counts do not fit their basis, as USD does.

    ``counts`` (N,) as authored; ``usable`` (N,) the vertices each curve's segments use; ``keep``
    (N,) the curves with at least one segment; ``vertex_index`` the authored vertices the kept curves
    use, in order; ``trimmed`` and ``dropped`` the indices of the curves that lose trailing vertices and
    of the curves left out.
    """

    def __init__(self, counts: np.ndarray, usable: np.ndarray, keep: np.ndarray) -> None:
        self.counts, self.usable, self.keep = counts, usable, keep
        self.trimmed = np.flatnonzero(keep & (usable != counts))
        self.dropped = np.flatnonzero(~keep)
        starts = np.zeros(len(counts) + 1, np.int64)
        np.cumsum(counts, out=starts[1:])
        use = np.where(keep, usable, 0)
        first = np.repeat(starts[:-1], use)
        local = np.arange(int(use.sum()), dtype=np.int64) - np.repeat(np.cumsum(use) - use, use)
        self.vertex_index = first + local

    @property
    def needed(self) -> bool:
        """Whether any curve is trimmed or dropped (False: the counts fit, nothing to repair)."""
        return bool(len(self.trimmed) or len(self.dropped))

    def select(self, values: np.ndarray, interpolation: str, varying: np.ndarray | None = None) -> np.ndarray:
        """The part of a primvar's ``values`` that the kept curves use. ``varying`` (N,): values per
        curve of a varying primvar (the authored curves'), needed for that interpolation."""
        if interpolation == "constant":
            return values
        if interpolation == "uniform":
            return values[self.keep]
        if interpolation == "vertex":
            return values[self.vertex_index]
        starts = np.zeros(len(varying) + 1, np.int64)
        np.cumsum(varying, out=starts[1:])
        n = np.where(self.keep, varying, 0)
        first = np.repeat(starts[:-1], n)
        local = np.arange(int(n.sum()), dtype=np.int64) - np.repeat(np.cumsum(n) - n, n)
        return values[first + local]


def repair(counts, type: str, basis: str = "bezier", wrap: str = "nonperiodic") -> Repair:
    """Read counts that do not fit the basis as USD reads them (``ComputeSegmentCounts``).

    USD computes a nonperiodic curve's segments with integer division, ``(n - 4) // vstep + 1``
    (linear ``n - 1``, pinned ``n - 1``), so the vertices past the last whole segment are unused and a
    curve too short for one segment has none; Storm draws the rest of the prim. fhm does the same:
    trailing vertices are left out and curves without a segment are dropped (OpenUSD's own test
    files hold both: ``testUsdGeomBasisCurves`` bezier curves of 5 vertices, ``pinnedCurves`` a pinned
    curve of 1). Periodic curves are not repaired: a count that does not fit their vstep stays an
    error (:func:`segment_counts`).

    >>> r = repair([5, 7, 3], "cubic", "bezier")
    >>> r.usable.tolist(), r.keep.tolist(), r.vertex_index.tolist()
    ([4, 7, 3], [True, True, False], [0, 1, 2, 3, 5, 6, 7, 8, 9, 10, 11])
    >>> repair([5, 3, 2, 1], "cubic", "bspline", "pinned").dropped.tolist()
    [3]
    """
    type, basis, wrap = _check_tokens(type, basis, wrap)
    counts = _check_counts(counts)
    usable = counts.copy()
    keep = np.ones(len(counts), bool)
    if wrap != "periodic":
        minimum, step, base, _ = _rule(type, basis, wrap)
        keep = counts >= minimum
        usable = np.where(keep, base + (counts - base) // step * step if step > 1 else counts, counts)
    return Repair(counts, usable, keep)


def _check_samples(samples_per_segment) -> int:
    s = samples_per_segment
    if isinstance(s, (bool, np.bool_)) or not isinstance(s, (int, np.integer)):
        raise ValidationError(f"must be an integer, got {s!r}", attribute="samples_per_segment")
    if not 1 <= int(s) <= MAX_SAMPLES:
        raise ValidationError(f"must be in [1, {MAX_SAMPLES}], got {s}", attribute="samples_per_segment")
    return int(s)


# --------------------------------------------------------------------------------------------
# evaluation
# --------------------------------------------------------------------------------------------
def _power(t: np.ndarray) -> np.ndarray:
    return np.stack([t**3, t**2, t, np.ones_like(t)], axis=-1)


class Evaluation:
    """How a batch of curves was tessellated: maps per-curve data onto the polyline points.

    Made by :func:`evaluate` (or directly, from the counts and tokens alone). Attributes:
    ``type``, ``basis``, ``wrap`` (as given), ``counts`` (vertices per curve), ``segments``
    (segments per curve), ``samples_per_segment``, ``polyline_counts`` (polyline points per curve)
    and ``size`` (polyline points in all).

    Polyline points per curve: linear ``n`` (periodic ``n + 1``, the first point repeated to close
    it); cubic ``segments * samples_per_segment + 1`` (periodic: the last equal to the first).

    >>> ev = Evaluation([4, 7], type="cubic", basis="bezier", samples_per_segment=4)
    >>> ev.segments.tolist(), ev.polyline_counts.tolist(), ev.size
    ([1, 2], [5, 9], 14)
    >>> ev.expected_size("varying"), ev.expected_size("vertex"), ev.expected_size("uniform")
    (5, 11, 2)
    """

    def __init__(self, counts, *, type: str, basis: str = "bezier", wrap: str = "nonperiodic",
                 samples_per_segment: int = DEFAULT_SAMPLES) -> None:
        kind, eff_basis, eff_wrap = _check_tokens(type, basis, wrap)
        s = _check_samples(samples_per_segment)
        counts = _check_counts(counts)
        segments = _segments(counts, kind, eff_basis, eff_wrap)
        if kind == "linear":
            poly = counts + 1 if eff_wrap == "periodic" else counts.copy()
        else:
            poly = segments * s + 1
        size = int(poly.sum())
        if size > limits.MAX_POINTS:
            raise LimitError(f"the polylines would have {size} points, above the limit of {limits.MAX_POINTS} "
                             "(fhm.model.limits.MAX_POINTS); use fewer samples per segment", attribute="points")
        self.type, self.basis, self.wrap = type, basis, wrap
        self._kind, self._basis, self._wrap = kind, eff_basis, eff_wrap
        self.samples_per_segment = s
        self.counts = counts
        self.segments = segments
        self.polyline_counts = poly
        self.size = size
        self._varying = _varying_counts(segments, eff_wrap)
        self._cache: dict[str, np.ndarray] = {}

    # -- sizes ----------------------------------------------------------------------------
    @property
    def varying_counts(self) -> np.ndarray:
        """(N,) values per curve of a ``varying`` primvar (segment ends)."""
        return self._varying.copy()

    def expected_size(self, interpolation: str) -> int:
        """Values a primvar with this USD ``interpolation`` must have."""
        if interpolation not in INTERPOLATIONS:
            raise ValidationError(f"unknown interpolation {interpolation!r}; valid: {', '.join(INTERPOLATIONS)}")
        if interpolation == "constant":
            return 1
        if interpolation == "uniform":
            return len(self.counts)
        if interpolation == "vertex":
            return int(self.counts.sum())
        return int(self._varying.sum())

    # -- index structures (computed once, on first use) ----------------------------------------
    def _get(self, key: str) -> np.ndarray:
        if key not in self._cache:
            self._cache[key] = getattr(self, "_make" + key)()
        return self._cache[key]

    @staticmethod
    def _starts(counts: np.ndarray) -> np.ndarray:
        starts = np.zeros(len(counts) + 1, dtype=np.int64)
        np.cumsum(counts, out=starts[1:])
        return starts

    def _make_final(self) -> np.ndarray:
        """Index of each curve's last polyline point."""
        return self._starts(self.polyline_counts)[1:] - 1

    def _make_inner(self) -> np.ndarray:
        """Mask of the polyline points that are not a curve's last point."""
        mask = np.ones(self.size, dtype=bool)
        mask[self._get("_final")] = False
        return mask

    def _make_curve_of_segment(self) -> np.ndarray:
        return np.repeat(np.arange(len(self.counts), dtype=np.int64), self.segments)

    def _make_local_segment(self) -> np.ndarray:
        """Each segment's index within its curve."""
        starts = self._starts(self.segments)
        cs = self._get("_curve_of_segment")
        return np.arange(int(starts[-1]), dtype=np.int64) - starts[cs]

    def _make_linear_index(self) -> np.ndarray:
        """Vertex index of each polyline point of a linear curve."""
        n = int(self.counts.sum())
        if self._wrap != "periodic":
            return np.arange(n, dtype=np.int64)
        idx = np.empty(self.size, dtype=np.int64)
        idx[self._get("_inner")] = np.arange(n, dtype=np.int64)
        idx[self._get("_final")] = self._starts(self.counts)[:-1]
        return idx

    def _make_control(self) -> np.ndarray:
        """(S, 4) indices of each cubic segment's control points (into the phantom-extended vertices if pinned)."""
        cs = self._get("_curve_of_segment")
        k = self._get("_local_segment")
        quad = np.arange(4, dtype=np.int64)
        if self._wrap == "pinned":  # nonperiodic over n + 2 vertices: P[-1], P[0..n-1], P[n]
            starts = self._starts(self.counts + 2)
            return (starts[cs] + k)[:, None] + quad
        starts = self._starts(self.counts)
        local = (k * VSTEP[self._basis])[:, None] + quad
        if self._wrap == "periodic":
            local %= self.counts[cs][:, None]
        return starts[cs][:, None] + local

    def _make_phantom(self) -> np.ndarray:
        """Mask, over the phantom-extended vertices of pinned curves, of the authored ones."""
        ext_starts = self._starts(self.counts + 2)
        mask = np.ones(int(ext_starts[-1]), dtype=bool)
        mask[ext_starts[:-1]] = False
        mask[ext_starts[1:] - 1] = False
        return mask

    # -- interpolation ----------------------------------------------------------------------
    def _make_base(self) -> np.ndarray:
        """Polyline row of each cubic segment's first sample (segment g of curve c: g * s + c)."""
        g = np.arange(len(self._get("_curve_of_segment")), dtype=np.int64)
        return g * self.samples_per_segment + self._get("_curve_of_segment")

    def _sample(self, columns: list[np.ndarray], weights: np.ndarray, last: np.ndarray | None) -> np.ndarray:
        """Polyline rows: sample j of segment g is ``sum_k weights[j, k] * columns[k][g]``, summed in a
        fixed order (so a curve's polyline does not depend on the batch it is evaluated in); each
        curve's last row is ``last`` (None: the curve's first row, closing it)."""
        segs, dim = columns[0].shape
        out = np.empty((self.size, dim), dtype=np.float64)
        base = self._get("_base")
        buf = np.empty((segs, dim), dtype=np.float64)
        tmp = np.empty_like(buf)
        for j in range(self.samples_per_segment):
            np.multiply(columns[0], weights[j, 0], out=buf)
            for k in range(1, len(columns)):
                np.multiply(columns[k], weights[j, k], out=tmp)
                buf += tmp
            out[base + j] = buf
        final = self._get("_final")
        out[final] = out[self._starts(self.polyline_counts)[:-1]] if last is None else last
        return out

    def _vertex(self, v: np.ndarray) -> np.ndarray:
        if self._kind == "linear":
            return v[self._get("_linear_index")]
        starts = self._starts(self.counts)
        first, last_v = starts[:-1], starts[1:] - 1
        authored = v
        if self._wrap == "pinned":
            ext = np.empty((len(v) + 2 * len(self.counts), v.shape[1]), dtype=np.float64)
            ext[self._get("_phantom")] = v
            ext_starts = self._starts(self.counts + 2)
            ext[ext_starts[:-1]] = 2.0 * v[first] - v[first + 1]
            ext[ext_starts[1:] - 1] = 2.0 * v[last_v] - v[last_v - 1]
            v = ext
        control = self._get("_control")  # (S, 4)
        columns = [v[control[:, k]] for k in range(4)]
        s = self.samples_per_segment
        matrix = BASIS_MATRICES[self._basis]
        weights = _power(np.arange(s, dtype=np.float64) / s) @ matrix  # (s, 4)
        last = None
        if self._wrap != "periodic":  # the end of each curve's last segment, t = 1
            end = _power(np.ones(1))[0] @ matrix
            ls = self._starts(self.segments)[1:] - 1
            last = columns[0][ls] * end[0]
            for k in range(1, 4):
                last += columns[k][ls] * end[k]
        out = self._sample(columns, weights, last)
        if self._wrap == "pinned":
            # A pinned curve passes through P[0] and P[n-1]: exactly so, not up to rounding
            # (the bspline weights 1/6, 4/6, 1/6 of P[-1], P[0], P[1] are not exact in binary).
            out[self._starts(self.polyline_counts)[:-1]] = authored[first]
            out[self._get("_final")] = authored[last_v]
        return out

    def _varying_values(self, v: np.ndarray) -> np.ndarray:
        if self._kind == "linear":
            return v[self._get("_linear_index")]
        s = self.samples_per_segment
        cs = self._get("_curve_of_segment")
        k = self._get("_local_segment")
        vstarts = self._starts(self._varying)
        b = k + 1
        if self._wrap == "periodic":
            b %= self.segments[cs]
        t = np.arange(s, dtype=np.float64) / s
        weights = np.stack([1.0 - t, t], axis=1)
        last = None if self._wrap == "periodic" else v[vstarts[1:] - 1]
        return self._sample([v[vstarts[cs] + k], v[vstarts[cs] + b]], weights, last)

    def interpolate(self, values, interpolation: str, *, attribute: str | None = None) -> np.ndarray:
        """Per-polyline-point values of a primvar (or widths) given with USD ``interpolation``.

        Parameters
        ----------
        values
            (K, ...) array: K must be :meth:`expected_size` of ``interpolation``.
        interpolation
            ``constant`` (broadcast), ``uniform`` (one per curve, repeated over its points),
            ``vertex`` (one per vertex, interpolated with the curve's basis, phantom points included
            for pinned curves), ``varying``/``faceVarying`` (one per segment end, linear in the
            segment parameter ``t``).
        attribute
            Name used in error messages (say ``"widths"``).

        Returns
        -------
        numpy.ndarray
            (M, ...) with M = ``self.size``: float64 for vertex and varying data, the input dtype
            for constant and uniform data.

        Raises
        ------
        fhm.errors.ValidationError
            Unknown interpolation, wrong number of values (the message says how many are expected),
            or non-numeric values where they must be interpolated.

        >>> ev = Evaluation([3], type="linear", wrap="periodic")
        >>> ev.interpolate(np.array([1.0, 2.0, 3.0]), "vertex").tolist()
        [1.0, 2.0, 3.0, 1.0]
        >>> ev.interpolate(np.array([7]), "uniform").tolist()
        [7, 7, 7, 7]
        """
        name = attribute or "primvar"
        expected = self.expected_size(interpolation)
        try:
            arr = np.asarray(values)
        except Exception as exc:
            raise ValidationError(f"cannot be read as an array: {exc}", attribute=name) from None
        if arr.ndim == 0 or len(arr) != expected:
            got = "a scalar" if arr.ndim == 0 else f"{len(arr)}"
            raise ValidationError(f"{interpolation} interpolation needs {expected} values, got {got}", attribute=name)
        if interpolation == "constant":
            return np.repeat(arr, self.size, axis=0)
        if interpolation == "uniform":
            return np.repeat(arr, self.polyline_counts, axis=0)
        if arr.dtype == object or arr.dtype.kind not in "iuf":
            raise ValidationError(f"must be numeric to be interpolated, got dtype {arr.dtype}", attribute=name)
        trailing = arr.shape[1:]
        flat = np.ascontiguousarray(arr, dtype=np.float64).reshape(len(arr), math.prod(trailing))
        if interpolation == "vertex":
            out = self._vertex(flat)
        else:
            out = self._varying_values(flat)
        return out.reshape((self.size, *trailing))


def evaluate(points, counts, *, type: str, basis: str = "bezier", wrap: str = "nonperiodic",
             samples_per_segment: int = DEFAULT_SAMPLES) -> tuple[np.ndarray, np.ndarray, Evaluation]:
    """The curves as polylines.

    Parameters
    ----------
    points
        (P, 3) vertices of all curves, one after the other (P = sum of ``counts``), finite.
    counts
        ``curveVertexCounts`` (N,).
    type, basis, wrap
        The BasisCurves tokens. ``basis`` is ignored for linear curves; ``pinned`` only changes
        cubic bspline and catmullRom curves (for the others it is ``nonperiodic``).
    samples_per_segment
        Polyline points per cubic segment, in [1, 64] (ignored by linear curves).

    Returns
    -------
    points : numpy.ndarray
        (M, 3) float64 polyline points.
    counts : numpy.ndarray
        (N,) int64 polyline points per curve: linear ``n`` (periodic ``n + 1``, closed by repeating
        the first point); cubic ``segments * samples_per_segment + 1``: each segment sampled at
        ``t = j / samples_per_segment``, ``j = 0 .. samples_per_segment - 1``, plus the curve's end
        (``t = 1`` of its last segment; periodic: the first point again, closing it).
    evaluation : Evaluation
        Maps primvars and widths onto the same polyline points.

    Raises
    ------
    fhm.errors.ValidationError
        Bad shapes, non-finite points, unknown tokens, counts that do not fit the basis, or
        ``samples_per_segment`` out of range.
    fhm.errors.LimitError
        When the polylines would have more than ``fhm.model.limits.MAX_POINTS`` points (checked
        before allocating them).

    Examples
    --------
    >>> pts = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]], float)
    >>> poly, counts, _ = evaluate(pts, [4], type="cubic", basis="catmullRom", wrap="pinned",
    ...                            samples_per_segment=2)
    >>> poly[:, 0].tolist(), counts.tolist()
    ([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0], [7])
    """
    ev = Evaluation(counts, type=type, basis=basis, wrap=wrap, samples_per_segment=samples_per_segment)
    pts = as_array("points", points, np.float64, (None, 3))
    check_finite("points", pts)
    total = int(ev.counts.sum())
    if len(pts) != total:
        raise ValidationError(f"has {len(pts)} points but curveVertexCounts sums to {total}", attribute="points")
    with np.errstate(over="ignore", invalid="ignore"):
        poly = ev.interpolate(pts, "vertex", attribute="points")
    if not np.isfinite(poly).all():
        raise ValidationError("coordinates too large to evaluate the curves (they overflow float64)",
                              attribute="points")
    return poly, ev.polyline_counts.copy(), ev
