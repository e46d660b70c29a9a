"""Explicit hairs: the per-strand baseline, and imported third-party hair."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import LimitError, ValidationError
from . import limits
from ._validate import as_array, check_finite, check_min, readonly
from .groom import DEFAULT_HAIR_WIDTH
from .head import Head


@dataclass(frozen=True, eq=False)
class Strands:
    """N explicit hairs stored as polylines (one polyline per hair).

    Parameters
    ----------
    points : (N, P, 3) or (M, 3) float32
        Hair points, root first. A 3-D array gives N hairs of P points each; a flat (M, 3)
        array needs ``counts``.
    counts : (N,) int32, optional
        Points per hair (each >= 2) when ``points`` is flat; sum(counts) == M.
    bundle_id : (N,) int32, optional
        Bundle each hair came from, or -1 when it belongs to no bundle (imported hair).
        Default: all -1.
    is_guide : (N,) bool, optional
        True for the hairs that are their bundle's guide. Default: all False.
    widths : float, (N,) or (M,) float32, optional
        Hair diameter, per groom, per hair or per point, >= 0 (0 at a tip is common). Stored per point.
    head : Head, optional

    Attributes
    ----------
    flat_points : (M, 3) float32
    counts : (N,) int32
    offsets : (N + 1,) int64, start of each hair in ``flat_points``
    """

    flat_points: np.ndarray
    counts: np.ndarray | None = None
    bundle_id: np.ndarray | None = None
    is_guide: np.ndarray | None = None
    widths: np.ndarray | float | None = None
    head: Head | None = None

    def __init__(self, points, counts=None, *, bundle_id=None, is_guide=None, widths=None, head=None):
        set_ = object.__setattr__
        arr = np.asarray(points) if not isinstance(points, np.ndarray) else points
        if arr.ndim == 3:
            if counts is not None:
                raise ValidationError("give counts only with flat (M, 3) points", attribute="counts")
            pts = as_array("points", arr, np.float32, (None, None, 3))
            n, p = pts.shape[:2]
            _check_size(n, n * p)
            cnt = np.full(n, p, np.int32)
            pts = pts.reshape(-1, 3)
        else:
            pts = as_array("points", arr, np.float32, (None, 3))
            if counts is None:
                raise ValidationError("flat (M, 3) points need counts (points per hair)", attribute="counts")
            cnt = as_array("counts", counts, np.int64, (None,), kind="i")
            _check_size(len(cnt), int(cnt.sum()) if len(cnt) else 0)
            check_min("counts", cnt, 2)
            if int(cnt.sum()) != len(pts):
                raise ValidationError(f"sum of counts is {int(cnt.sum())} but there are {len(pts)} points",
                                      attribute="counts")
            cnt = cnt.astype(np.int32)
        n = len(cnt)
        if n < 1:
            raise ValidationError("need at least one hair", attribute="points")
        if cnt.min() < 2:
            raise ValidationError(f"every hair needs at least 2 points, got {cnt.min()}", attribute="points")
        check_finite("points", pts)
        if bundle_id is None:
            bid = np.full(n, -1, np.int32)
        else:
            bid = as_array("bundle_id", bundle_id, np.int32, (n,), kind="i")
            check_min("bundle_id", bid, -1)
        if is_guide is None:
            guide = np.zeros(n, bool)
        else:
            guide = as_array("is_guide", is_guide, np.bool_, (n,), kind="b")
        m = len(pts)
        if widths is None:
            widths = DEFAULT_HAIR_WIDTH
        w = np.asarray(widths)
        if w.ndim == 0:
            w = np.full(m, w, np.float32)
        elif w.shape == (n,) and n != m:
            w = np.repeat(as_array("widths", w, np.float32, (n,)), cnt)
        w = as_array("widths", w, np.float32, (m,))
        check_finite("widths", w)
        check_min("widths", w, 0.0)  # zero at a tip is common in real grooms
        if head is not None and not isinstance(head, Head):
            raise ValidationError(f"must be a fhm.model.Head, got {type(head).__name__}", attribute="head")
        set_(self, "flat_points", readonly(pts))
        set_(self, "counts", readonly(cnt))
        set_(self, "bundle_id", readonly(bid))
        set_(self, "is_guide", readonly(guide))
        set_(self, "widths", readonly(w))
        set_(self, "head", head)
        offsets = np.zeros(n + 1, np.int64)
        np.cumsum(cnt, out=offsets[1:])
        set_(self, "offsets", readonly(offsets))

    @property
    def n_strands(self) -> int:
        """N, the number of hairs."""
        return int(len(self.counts))

    @property
    def n_points(self) -> int:
        """M, the total number of points."""
        return int(len(self.flat_points))

    @property
    def is_uniform(self) -> bool:
        """True when every hair has the same number of points."""
        return bool((self.counts == self.counts[0]).all())

    @property
    def points(self) -> np.ndarray:
        """(N, P, 3) float32 view of the points; only for uniform strands (see is_uniform)."""
        if not self.is_uniform:
            raise ValidationError("hairs have differing point counts; use flat_points and counts",
                                  attribute="points")
        return self.flat_points.reshape(self.n_strands, int(self.counts[0]), 3)

    def strand(self, i: int) -> np.ndarray:
        """(counts[i], 3) points of hair ``i``."""
        return self.flat_points[self.offsets[i]:self.offsets[i + 1]]

    def subset(self, idx) -> Strands:
        """The hairs ``idx`` (in that order; repeats allowed), with their widths, bundle ids, guide flags and head.

        >>> s = Strands([[[0, 0, 0], [0, 1, 0]], [[1, 0, 0], [1, 1, 0]]])
        >>> s.subset([1, 1, 0]).flat_points[:, 0].tolist()
        [1.0, 1.0, 1.0, 1.0, 0.0, 0.0]
        """
        idx = np.asarray(idx, np.int64)
        counts = self.counts[idx].astype(np.int64)
        starts = np.zeros(len(idx), np.int64)
        np.cumsum(counts[:-1], out=starts[1:])
        src = np.arange(int(counts.sum()), dtype=np.int64) + np.repeat(self.offsets[idx] - starts, counts)
        return Strands(self.flat_points[src], counts, bundle_id=self.bundle_id[idx], is_guide=self.is_guide[idx],
                       widths=self.widths[src], head=self.head)

    @property
    def storage_values(self) -> int:
        """Values the per-strand baseline stores, counted as the paper does (§2.4): points x 3."""
        return int(self.flat_points.size)

    def with_(self, **changes) -> Strands:
        """A validated copy with some fields replaced."""
        kw = dict(points=self.flat_points, counts=self.counts, bundle_id=self.bundle_id,
                  is_guide=self.is_guide, widths=self.widths, head=self.head)
        kw.update(changes)
        return Strands(**kw)

    def __repr__(self) -> str:
        return f"Strands(hairs={self.n_strands}, points={self.n_points}, head={'yes' if self.head else 'no'})"


def _check_size(n_hairs: int, n_points: int) -> None:
    if n_hairs > limits.MAX_HAIRS:
        raise LimitError(f"{n_hairs:,} hairs exceed the cap of {limits.MAX_HAIRS:,} (fhm.model.limits.MAX_HAIRS)",
                         attribute="points")
    if n_points > limits.MAX_POINTS:
        raise LimitError(f"{n_points:,} points exceed the cap of {limits.MAX_POINTS:,} (fhm.model.limits.MAX_POINTS)",
                         attribute="points")

