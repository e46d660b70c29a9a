"""Animation frames, duck-typed: the inspector's one contact with time-sampled hair.

``fhm.io.load`` cannot read time-sampled files yet and ``fhm.animate`` does not exist yet, so
the inspector recognises an animation by its shape rather than its class. An object is an
animation when it has either

- ``frames``: a sequence (``len`` and ``[i]``) of :class:`~fhm.model.Groom` or
  :class:`~fhm.model.Strands`, one per frame; or
- ``n_frames`` (int) and a method ``at(i)`` or ``groom_at(i)`` returning the Groom or Strands
  of frame ``i``.

Frames are addressed by index ``0 .. n_frames - 1``. Anything else (a Groom, Strands) has no
frames.
"""

from __future__ import annotations

from collections.abc import Sequence

from ..errors import FhmError, ValidationError
from ..model import Groom, Strands


def frame_count(obj) -> int | None:
    """Number of frames of an animation-like ``obj``, or None when it is a single Groom/Strands."""
    if isinstance(obj, (Groom, Strands)):
        return None
    frames = getattr(obj, "frames", None)
    if isinstance(frames, Sequence) and not isinstance(frames, (str, bytes)):
        return len(frames)
    n = getattr(obj, "n_frames", None)
    if isinstance(n, int) and (callable(getattr(obj, "at", None)) or callable(getattr(obj, "groom_at", None))):
        return n
    return None


def at_frame(obj, frame: int | None = None) -> Groom | Strands:
    """The Groom or Strands shown at ``frame`` (default: the first frame of an animation).

    Raises
    ------
    fhm.FhmError
        ``obj`` is neither hair nor an animation, ``frame`` is given for an object without frames,
        or ``frame`` is out of range.
    """
    n = frame_count(obj)
    if n is None:
        if not isinstance(obj, (Groom, Strands)):
            raise FhmError(f"cannot inspect a {type(obj).__name__}: expected a fhm Groom, Strands or animation")
        if frame not in (None, 0):
            kind = "a groom" if isinstance(obj, Groom) else "strands"
            raise FhmError(f"frame {frame}: this holds {kind}, not an animation (it has no frames)")
        return obj
    if n < 1:
        raise FhmError("the animation has no frames")
    i = 0 if frame is None else frame
    if isinstance(i, float) and i.is_integer():
        i = int(i)
    if isinstance(i, bool) or not isinstance(i, int) or not 0 <= i < n:
        raise ValidationError(f"must be a frame index in [0, {n - 1}], got {frame!r}", attribute="frame")
    frames = getattr(obj, "frames", None)
    if isinstance(frames, Sequence):
        item = frames[i]
    else:
        get = getattr(obj, "at", None) or obj.groom_at
        item = get(i)
    if not isinstance(item, (Groom, Strands)):
        raise FhmError(f"frame {i} of the animation is a {type(item).__name__}, not a Groom or Strands")
    return item
