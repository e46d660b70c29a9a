"""The fractional hair model: bundles of one guide plus four attributes (PAPER.md §2)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..errors import LimitError, ValidationError
from . import limits
from ._validate import as_array, check_finite, check_min, check_unit_rows, readonly
from .head import Head

SHAPE_MAX = 60000.0
"""Largest shape-mode component (stage units): shape modes are stored as half floats (``half[]``)."""

DEFAULT_HAIR_WIDTH = 80e-6
"""Default hair diameter in metres (human scalp hair is roughly 50-100 micrometres)."""


@dataclass(frozen=True, eq=False)
class Groom:
    """B bundles of hair, each one guide polyline and four attributes (PAPER.md §2.2).

    Parameters
    ----------
    guides : (B, P, 3) float32
        Guide hair ("reference hair") of each bundle, root first. All guides share P >= 2
        points (the paper uses P = 20).
    branch_count : (B,) int32
        Branch hairs per bundle ("hair count"), >= 0; the bundle has ``branch_count + 1`` hairs.
    thickness : (B,) float32
        Root spread of the branches around the guide, stage units, >= 0.
    randomness : (B,) float32
        Spread of the branch directions, radians, >= 0.
    scalp_direction : (B, 3) float32
        Unit normal of the scalp at each bundle's root.
    seed : int
        Key of the counter-based random numbers that make the branches, 0 <= seed < 2**31.
    hair_width : float
        Hair diameter, stage units, > 0.
    color : (B, 3) float32 or None
        Optional linear RGB per bundle, in [0, 1].
    head : Head or None
        The head the hair grows from.
    shape : (B, R, Q, 3) float32 or None
        Optional *shape modes* (the ``fractional-shape`` extension, :mod:`fhm.generate.shape`): per
        bundle, R modes of how its branches deviate from the guide along their length, each given at
        Q knots (arc-length fractions 1/Q, 2/Q, ..., 1 of the guide; zero at the root) as
        (tangent, normal, binormal) components in metres in the guide's rotation-minimising frame.
        Branch k of bundle b adds ``sum_r z_r mode_r`` to its points: z_0, z_1 its root offset over
        ``thickness`` (the modes that fan out or gather in with the root), the others truncated
        standard normals. R >= 2, 1 <= Q <= P - 1. None (the paper's model): no shape variation.

    Notes
    -----
    Total hairs = B + sum(branch_count); it and the expanded point count are capped by
    :mod:`fhm.model.limits` so that absurd counts fail here, before any expansion.
    """

    guides: np.ndarray
    branch_count: np.ndarray
    thickness: np.ndarray
    randomness: np.ndarray
    scalp_direction: np.ndarray
    seed: int = 0
    hair_width: float = DEFAULT_HAIR_WIDTH
    color: np.ndarray | None = None
    head: Head | None = None
    shape: np.ndarray | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        g = as_array("guides", self.guides, np.float32, (None, None, 3))
        b, p = g.shape[:2]
        if b < 1:
            raise ValidationError("a groom needs at least one bundle", attribute="guides")
        if p < 2:
            raise ValidationError(f"guides need at least 2 points each, got {p}", attribute="guides")
        check_finite("guides", g)
        n = as_array("branch_count", self.branch_count, np.int64, (b,), kind="i")
        check_min("branch_count", n, 0)
        total = b + int(n.sum())
        if total > limits.MAX_HAIRS:
            raise LimitError(
                f"{total:,} hairs (guides + branches) exceed the cap of {limits.MAX_HAIRS:,} "
                "(fhm.model.limits.MAX_HAIRS)", attribute="branch_count")
        if total * p > limits.MAX_POINTS:
            raise LimitError(
                f"{total * p:,} expanded points exceed the cap of {limits.MAX_POINTS:,} "
                "(fhm.model.limits.MAX_POINTS)", attribute="branch_count")
        n = n.astype(np.int32)
        t = as_array("thickness", self.thickness, np.float32, (b,))
        check_finite("thickness", t)
        check_min("thickness", t, 0.0)
        r = as_array("randomness", self.randomness, np.float32, (b,))
        check_finite("randomness", r)
        check_min("randomness", r, 0.0)
        s = as_array("scalp_direction", self.scalp_direction, np.float32, (b, 3))
        check_finite("scalp_direction", s)
        check_unit_rows("scalp_direction", s)
        seed = self.seed
        if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
            raise ValidationError(f"must be an integer, got {seed!r}", attribute="seed")
        if not 0 <= int(seed) <= limits.MAX_SEED:
            raise ValidationError(f"must be in [0, {limits.MAX_SEED}], got {seed}", attribute="seed")
        w = np.float32(self.hair_width)
        if not np.isfinite(w) or w <= 0:
            raise ValidationError(f"must be a positive finite diameter, got {self.hair_width!r}", attribute="hair_width")
        if self.color is not None:
            c = as_array("color", self.color, np.float32, (b, 3))
            check_finite("color", c)
            check_min("color", c, 0.0)
            set_(self, "color", readonly(c))
        if self.shape is not None:
            m = as_array("shape", self.shape, np.float32, (b, None, None, 3))
            if m.shape[1] < 2 or not 1 <= m.shape[2] <= p - 1:
                raise ValidationError(f"shape modes must be (B, R, Q, 3) with R >= 2 and 1 <= Q <= P - 1 = {p - 1}, "
                                      f"got {m.shape}", attribute="shape")
            check_finite("shape", m)
            if np.abs(m).max(initial=0.0) > SHAPE_MAX:
                raise ValidationError(f"shape modes must be at most {SHAPE_MAX:g} in size (stored as half floats), "
                                      f"got {float(np.abs(m).max()):g}", attribute="shape")
            m = m.astype(np.float16).astype(np.float32)  # what the file stores (half[]): round trips exact
            set_(self, "shape", readonly(m))
        if self.head is not None and not isinstance(self.head, Head):
            raise ValidationError(f"must be a fhm.model.Head, got {type(self.head).__name__}", attribute="head")
        set_(self, "guides", readonly(g))
        set_(self, "branch_count", readonly(n))
        set_(self, "thickness", readonly(t))
        set_(self, "randomness", readonly(r))
        set_(self, "scalp_direction", readonly(s))
        set_(self, "seed", int(seed))
        set_(self, "hair_width", float(w))

    # -- sizes ------------------------------------------------------------------------------
    @property
    def n_bundles(self) -> int:
        """B, the number of bundles (= guides)."""
        return int(self.guides.shape[0])

    @property
    def points_per_guide(self) -> int:
        """P, the number of points of every guide."""
        return int(self.guides.shape[1])

    @property
    def n_branches(self) -> int:
        """Total branch hairs, sum(branch_count)."""
        return int(self.branch_count.sum(dtype=np.int64))

    @property
    def total_hairs(self) -> int:
        """Guides + branches: the hairs the groom stands for."""
        return self.n_bundles + self.n_branches

    @property
    def storage_values(self) -> int:
        """Values the fractional model stores, counted as the paper does (§2.4).

        Guide points x 3 + branch count + thickness + randomness + scalp direction (3) per
        bundle: 60 + 1 + 1 + 1 + 3 = 66 for a 20-point bundle. Groom-wide constants (seed,
        hair width) are not counted, as the paper does not count them. Shape modes, when
        present, add their R x Q x 3 values per bundle.
        """
        return int(self.guides.size + self.branch_count.size + self.thickness.size
                   + self.randomness.size + self.scalp_direction.size
                   + (0 if self.shape is None else self.shape.size))

    @property
    def shape_rank(self) -> int:
        """R, the number of shape modes per bundle (0 without them)."""
        return 0 if self.shape is None else int(self.shape.shape[1])

    def with_(self, **changes) -> Groom:
        """A validated copy with some fields replaced (``groom.with_(randomness=r)``)."""
        return replace(self, **changes)

    def __repr__(self) -> str:
        return (f"Groom(bundles={self.n_bundles}, points_per_guide={self.points_per_guide}, "
                f"hairs={self.total_hairs}, seed={self.seed}, head={'yes' if self.head else 'no'}"
                + (f", shape_modes={self.shape_rank}x{self.shape.shape[2]}" if self.shape is not None else "") + ")")
