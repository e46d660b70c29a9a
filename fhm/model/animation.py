"""An animated groom: per-frame guide points and bundle randomness over a rest groom (PAPER.md §4)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import LimitError, ValidationError
from . import limits
from ._validate import as_array, check_finite, check_min, readonly
from .groom import Groom


@dataclass(frozen=True, eq=False)
class Animation:
    """F frames of a groom whose guides move (the paper's wind animation, Fig. 7-9).

    Parameters
    ----------
    groom : Groom
        The rest groom: its guides are the rest shape, its other attributes (branch count,
        thickness, scalp direction, seed, hair width, head) hold in every frame.
    points : (F, B, P, 3) float32
        Guide points of every frame. Frame i is at time code ``start_frame + i``.
    randomness : (F, B) float32
        Bundle randomness of every frame (PAPER.md §4: randomness may grow with deformation).
    fps : float
        Frames per second (USD ``timeCodesPerSecond``), default 24.
    start_frame : float
        Time code of the first frame, default 1.

    The branches of frame i are expanded from ``frame(i)`` like those of any groom: they follow
    their guide, with the frame's randomness.
    """

    groom: Groom
    points: np.ndarray
    randomness: np.ndarray
    fps: float = 24.0
    start_frame: float = 1.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if not isinstance(self.groom, Groom):
            raise ValidationError(f"must be a fhm.Groom, got {type(self.groom).__name__}", attribute="groom")
        b, p = self.groom.n_bundles, self.groom.points_per_guide
        shape = np.shape(self.points)
        if len(shape) == 4 and shape[0] > limits.MAX_TIME_SAMPLES:
            raise LimitError(f"{shape[0]:,} frames exceed the cap of {limits.MAX_TIME_SAMPLES:,} "
                             "(fhm.model.limits.MAX_TIME_SAMPLES)", attribute="points")
        if len(shape) == 4 and shape[0] * b * p > limits.MAX_POINTS:
            raise LimitError(f"{shape[0]:,} frames x {b * p:,} guide points exceed the cap of {limits.MAX_POINTS:,}",
                             attribute="points")
        pts = as_array("points", self.points, np.float32, (None, b, p, 3))
        if len(pts) < 1:
            raise ValidationError("an animation needs at least one frame", attribute="points")
        check_finite("points", pts)
        rnd = as_array("randomness", self.randomness, np.float32, (len(pts), b))
        check_finite("randomness", rnd)
        check_min("randomness", rnd, 0.0)
        fps = float(self.fps)
        if not np.isfinite(fps) or fps <= 0:
            raise ValidationError(f"must be a positive number, got {self.fps!r}", attribute="fps")
        start = float(self.start_frame)
        if not np.isfinite(start):
            raise ValidationError(f"must be finite, got {self.start_frame!r}", attribute="start_frame")
        set_(self, "points", readonly(pts))
        set_(self, "randomness", readonly(rnd))
        set_(self, "fps", fps)
        set_(self, "start_frame", start)

    @property
    def n_frames(self) -> int:
        """F, the number of frames."""
        return int(self.points.shape[0])

    @property
    def time_codes(self) -> np.ndarray:
        """(F,) float64 USD time code of every frame."""
        return self.start_frame + np.arange(self.n_frames, dtype=np.float64)

    def frame(self, i: int) -> Groom:
        """The groom of frame ``i`` (0-based; negative counts from the end)."""
        n = self.n_frames
        if not -n <= int(i) < n:
            raise ValidationError(f"frame index {i} out of range for {n} frames", attribute="frame")
        return self.groom.with_(guides=self.points[i], randomness=self.randomness[i])

    at = frame  # the name fhm.inspect looks for

    def frame_at_time(self, time_code: float) -> Groom:
        """The groom at a USD time code (``start_frame`` is the first frame); must be a frame's code."""
        i = float(time_code) - self.start_frame
        if i != round(i) or not 0 <= i < self.n_frames:
            raise ValidationError(f"time code {time_code} is not a frame: frames are {self.start_frame:g} .. "
                                  f"{self.start_frame + self.n_frames - 1:g}", attribute="frame")
        return self.frame(int(i))

    @property
    def frames(self) -> tuple[Groom, ...]:
        """Every frame as a Groom (what ``usd_exporters.export`` takes)."""
        return tuple(self.frame(i) for i in range(self.n_frames))

    @property
    def head(self):
        """The head of the rest groom."""
        return self.groom.head

    def __repr__(self) -> str:
        return (f"Animation(frames={self.n_frames}, bundles={self.groom.n_bundles}, fps={self.fps:g}, "
                f"start_frame={self.start_frame:g})")
