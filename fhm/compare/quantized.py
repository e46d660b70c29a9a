"""Quantized explicit strands: the representation production pipelines store, for equal-bytes comparisons.

Unreal Engine's newest groom layout packs strand points with 10 bits per axis plus a per-curve (or
per-block) offset and scale - about 5.33 bytes a point against USD crate's 12 for float32. This
module is that representation, entropy-coded with zstandard:

1. optionally keep a seeded random subset of the strands (``keep``) and resample them by arc
   length (``points``);
2. per curve and axis, ``offset`` = the curve's min corner and ``scale`` = extent / (2^bits - 1)
   (float32, rounded so that ``offset <= min`` and ``offset + (2^bits - 1) scale >= max``); every
   coordinate becomes ``q = round((x - offset) / scale)`` in [0, 2^bits - 1] (``q = 0`` on an axis
   where the curve has no extent, ``scale = 0``). Decoding gives ``offset + q scale``, so each
   axis is within ``scale / 2`` (:func:`step` / 2) of the input, plus float32 rounding;
3. ``q`` is delta-coded along each strand (the root absolute, then differences), and the whole
   payload is compressed with zstandard.

Byte layout (all little-endian)::

    header, 40 bytes, uncompressed            struct "<4sBBHQQQQ"
        magic        4s   b"FHMQ"
        version      u8   1
        bits         u8   1..16
        reserved     u16  0
        curves       u64  N >= 1
        points       u64  M >= 2 N
        payload      u64  decompressed payload bytes = 38 N + 3 (M - N) d, d = 2 (bits <= 15) or 4
        frame        u64  bytes of the zstd frame that follows (the rest of the blob)
    one zstd frame (content size and checksum recorded) holding the payload, six arrays in order:
        counts   N      u32   points per curve
        widths   N      f32   mean width of each curve
        offset   3 x N  f32   per-axis planes (all x, then all y, then all z)
        scale    3 x N  f32   per-axis planes
        roots    3 x N  u16   q of each curve's first point, per-axis planes
        deltas   3 x (M - N)  i16 (i32 for bits = 16)  q[j] - q[j - 1] for the other points,
                 curve after curve, per-axis planes

Each array is stored byte-shuffled (all first bytes of its little-endian items, then all second
bytes, ...: the Blosc "shuffle"), which zstd compresses 5-10 % better than the items as they are.

The decoded hair keeps only what is stored: points, counts and one width per curve (no head,
bundle ids or guide flags).

>>> import numpy as np
>>> from fhm.model import Strands
>>> hair = Strands(np.random.default_rng(0).random((100, 16, 3), dtype=np.float32))
>>> back = decode(encode(hair, bits=10))
>>> bound = np.repeat(step(hair, 10), 16, axis=0) / 2 + 1e-6
>>> back.n_strands, bool((np.abs(back.flat_points - hair.flat_points) <= bound).all())
(100, True)
"""

from __future__ import annotations

import math
import struct
from numbers import Real

import numpy as np
import zstandard

from ..errors import FhmError, FileFormatError, LimitError, ValidationError
from ..model import Strands, limits

__all__ = ["MAGIC", "VERSION", "HEADER", "encode", "decode", "step", "quantized", "for_budget"]

MAGIC = b"FHMQ"
"""First four bytes of every encoded blob."""

VERSION = 1
"""Layout version written by :func:`encode`; :func:`decode` reads only this one."""

HEADER = struct.Struct("<4sBBHQQQQ")
"""The fixed uncompressed header: magic, version, bits, reserved (0), curves, points, payload bytes, frame bytes."""

_CURVE_BYTES = 4 + 4 + 12 + 12 + 6
"""Payload bytes per curve: count u32, width f32, offset 3 f32, scale 3 f32, root 3 u16."""

_MAX_RATIO = 1 << 15
"""Most payload bytes per zstd frame byte: a block holds at most 128 KiB and costs at least 4 bytes (RFC 8878),
so a header declaring more than this is refused before the decompressor allocates its output."""


# -- validation -------------------------------------------------------------------------------------------------------

def _check_hair(hair) -> Strands:
    if not isinstance(hair, Strands):
        raise ValidationError(f"must be a fhm.model.Strands, got {type(hair).__name__}", attribute="hair")
    return hair


def _check_int(name: str, value, lo: int, hi: int | None = None) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValidationError(f"must be an integer, got {value!r}", attribute=name)
    v = int(value)
    if v < lo or (hi is not None and v > hi):
        rng = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
        raise ValidationError(f"must be {rng}, got {v}", attribute=name)
    return v


def _check_keep(keep) -> float:
    if isinstance(keep, (bool, np.bool_)) or not isinstance(keep, (Real, np.floating, np.integer)):
        raise ValidationError(f"must be a number in (0, 1], got {keep!r}", attribute="keep")
    k = float(keep)
    if not (math.isfinite(k) and 0.0 < k <= 1.0):
        raise ValidationError(f"must be in (0, 1], got {keep!r}", attribute="keep")
    return k


def _check_points(points) -> int | None:
    return None if points is None else _check_int("points", points, 2)


def _check_bits(bits) -> int:
    return _check_int("bits", bits, 1, 16)


# -- the transform ----------------------------------------------------------------------------------------------------

def _n_kept(n: int, keep: float) -> int:
    """Strands kept out of ``n``: round(keep n) (halves up), at least 1."""
    return min(n, max(1, int(math.floor(keep * n + 0.5))))


def _subset(n: int, keep: float, seed: int) -> np.ndarray:
    """Sorted indices of the kept strands: the first round(keep n) of a seeded permutation.

    The subsets for one seed are nested (a larger ``keep`` keeps a superset), so the encoded size
    grows with ``keep``.
    """
    k = _n_kept(n, keep)
    if k == n:
        return np.arange(n, dtype=np.int64)
    return np.sort(np.random.default_rng(seed).permutation(n)[:k]).astype(np.int64)


def _gather(hair: Strands, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points (float64, flat) and counts of the strands ``idx``."""
    if len(idx) == hair.n_strands:
        return hair.flat_points.astype(np.float64), hair.counts.astype(np.int64)
    sub = hair.subset(idx)
    return sub.flat_points.astype(np.float64), sub.counts.astype(np.int64)


def _frame(pts: np.ndarray, starts: np.ndarray, bits: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-curve float32 (offset, scale), each (N, 3): offset <= min and offset + L scale >= max, L = 2^bits - 1."""
    lo = np.minimum.reduceat(pts, starts, axis=0)
    hi = np.maximum.reduceat(pts, starts, axis=0)
    off = lo.astype(np.float32)
    off = np.where(off.astype(np.float64) > lo, np.nextafter(off, np.float32(-np.inf)), off)
    levels = float((1 << bits) - 1)
    ext = hi - off.astype(np.float64)
    scale = (ext / levels).astype(np.float32)
    scale = np.where(scale.astype(np.float64) * levels < ext, np.nextafter(scale, np.float32(np.inf)), scale)
    return off, scale


def _quantize(pts: np.ndarray, counts: np.ndarray, bits: int):
    starts = np.zeros(len(counts), np.int64)
    np.cumsum(counts[:-1], out=starts[1:])
    off, scale = _frame(pts, starts, bits)
    s = np.repeat(scale.astype(np.float64), counts, axis=0)
    o = np.repeat(off.astype(np.float64), counts, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.where(s > 0, np.rint((pts - o) / np.where(s > 0, s, 1.0)), 0.0)
    q = np.clip(q, 0, (1 << bits) - 1).astype(np.int32)
    return starts, off, scale, q


def _shuffle(a: np.ndarray, dtype: str) -> bytes:
    """Little-endian bytes of ``a`` (C order), byte-shuffled: byte 0 of every item, then byte 1, ..."""
    b = np.ascontiguousarray(a, dtype=dtype).reshape(-1)
    size = b.dtype.itemsize
    if size == 1:
        return b.tobytes()
    return np.ascontiguousarray(b.view(np.uint8).reshape(-1, size).T).tobytes()


def _unshuffle(buf: memoryview, pos: int, n: int, dtype: str) -> tuple[np.ndarray, int]:
    dt = np.dtype(dtype)
    size = dt.itemsize * n
    raw = np.frombuffer(buf, np.uint8, count=size, offset=pos)
    a = np.ascontiguousarray(raw.reshape(dt.itemsize, n).T).view(dt).reshape(n)
    return a, pos + size


def _delta_dtype(bits: int) -> str:
    return "<i2" if bits <= 15 else "<i4"


def _payload_size(n: int, m: int, bits: int) -> int:
    return _CURVE_BYTES * n + 3 * (m - n) * np.dtype(_delta_dtype(bits)).itemsize


def _prepare(hair: Strands, keep: float, points: int | None, seed: int):
    """Points (flat float64), counts (int64) and mean widths (float32) of the strands to encode."""
    idx = _subset(hair.n_strands, keep, seed)
    w = np.asarray(hair.widths, np.float64)
    if w.ndim == 0:
        widths = np.full(hair.n_strands, w, np.float64)
    else:
        widths = np.add.reduceat(w, hair.offsets[:-1]) / hair.counts
    widths = widths[idx].astype(np.float32)
    if points is None:
        pts, counts = _gather(hair, idx)
    else:
        if len(idx) * points > limits.MAX_POINTS:
            raise LimitError(f"{len(idx):,} strands x {points:,} points exceed the cap of {limits.MAX_POINTS:,} "
                             "(fhm.model.limits.MAX_POINTS)", attribute="points")
        from ..fit.fitting import resample  # loads the numba kernels only when resampling

        sub_pts, sub_counts = _gather(hair, idx)
        sub = Strands(sub_pts.astype(np.float32), sub_counts)
        pts = resample(sub, points).reshape(-1, 3)
        counts = np.full(len(idx), points, np.int64)
    return pts, counts, widths


# -- public API -------------------------------------------------------------------------------------------------------

def encode(hair: Strands, *, bits: int = 10, keep: float = 1.0, points: int | None = None, seed: int = 0,
           level: int = 19) -> bytes:
    """The quantized, zstd-compressed form of ``hair`` (module notes give the byte layout).

    Parameters
    ----------
    hair : Strands
    bits : int, 1..16
        Bits per axis of each quantized coordinate.
    keep : float, (0, 1]
        Fraction of the strands kept: the first ``max(1, round(keep N))`` (halves rounded up) of
        ``numpy.random.default_rng(seed).permutation(N)``, in their original order. All of them
        for ``keep = 1``.
    points : int >= 2, optional
        Resample every kept strand by arc length to this many points first
        (:func:`fhm.fit.resample`); None keeps the strands' own points.
    seed : int >= 0
        Seed of the strand subset (unused when every strand is kept).
    level : int, 1..22
        zstandard compression level.

    Returns
    -------
    bytes
        Equal input gives equal bytes.
    """
    hair = _check_hair(hair)
    bits = _check_bits(bits)
    keep = _check_keep(keep)
    points = _check_points(points)
    seed = _check_int("seed", seed, 0)
    level = _check_int("level", level, 1, zstandard.MAX_COMPRESSION_LEVEL)
    pts, counts, widths = _prepare(hair, keep, points, seed)
    starts, off, scale, q = _quantize(pts, counts, bits)
    n, m = len(counts), len(pts)
    rest = np.ones(m, bool)
    rest[starts] = False
    deltas = np.diff(q, axis=0, prepend=q[:1])[rest]
    payload = b"".join([
        _shuffle(counts, "<u4"),
        _shuffle(widths, "<f4"),
        _shuffle(off.T, "<f4"),
        _shuffle(scale.T, "<f4"),
        _shuffle(q[starts].T, "<u2"),
        _shuffle(deltas.T, _delta_dtype(bits)),
    ])
    assert len(payload) == _payload_size(n, m, bits)
    cctx = zstandard.ZstdCompressor(level=level, write_checksum=True, write_content_size=True, threads=0)
    frame = cctx.compress(payload)
    return HEADER.pack(MAGIC, VERSION, bits, 0, n, m, len(payload), len(frame)) + frame


def decode(blob: bytes, *, source: str = "<bytes>") -> Strands:
    """The hair of :func:`encode`'s output.

    Parameters
    ----------
    blob : bytes-like
    source : str
        Where ``blob`` came from, named in errors.

    Raises
    ------
    FileFormatError
        One line naming ``source`` and what is wrong: wrong magic, unknown version, truncated data
        or trailing bytes, sizes that do not add up or exceed :mod:`fhm.model.limits` (checked
        from the header before anything is decompressed or allocated), a corrupt zstd frame,
        or decoded values out of range (counts, non-finite or negative offsets/scales/widths,
        quantized coordinates outside [0, 2^bits - 1]).
    """
    def fail(message: str) -> FileFormatError:
        return FileFormatError(message, file=source)

    try:
        buf = memoryview(blob).cast("B")
    except TypeError:
        raise fail(f"expected bytes, got {type(blob).__name__}") from None
    if len(buf) < HEADER.size:
        raise fail(f"truncated: {len(buf)} bytes, the header alone needs {HEADER.size}")
    magic, version, bits, reserved, n, m, size, frame_size = HEADER.unpack_from(buf)
    if magic != MAGIC:
        raise fail(f"not a quantized-strands blob (magic {bytes(magic)!r}, expected {MAGIC!r})")
    if version != VERSION:
        raise fail(f"unknown quantized-strands version {version} (this fhm reads version {VERSION})")
    if not 1 <= bits <= 16:
        raise fail(f"bits per axis is {bits}, must be in [1, 16]")
    if reserved != 0:
        raise fail(f"reserved header field is {reserved}, must be 0")
    if n < 1:
        raise fail("the header declares no curves")
    if n > limits.MAX_HAIRS:
        raise fail(f"the header declares {n:,} curves, over the cap of {limits.MAX_HAIRS:,} (fhm.model.limits.MAX_HAIRS)")
    if m > limits.MAX_POINTS:
        raise fail(f"the header declares {m:,} points, over the cap of {limits.MAX_POINTS:,} "
                   "(fhm.model.limits.MAX_POINTS)")
    if m < 2 * n:
        raise fail(f"the header declares {m:,} points for {n:,} curves (each curve needs at least 2)")
    expected = _payload_size(n, m, bits)
    if size != expected:
        raise fail(f"the header declares a {size:,}-byte payload but {n:,} curves and {m:,} points "
                   f"at {bits} bits need {expected:,}")
    have = len(buf) - HEADER.size
    if have < frame_size:
        raise fail(f"truncated: the zstd frame has {have:,} of its {frame_size:,} bytes")
    if have > frame_size:
        raise fail(f"{have - frame_size:,} bytes of trailing data after the {frame_size:,}-byte zstd frame")
    if size > _MAX_RATIO * frame_size:
        raise fail(f"a {frame_size:,}-byte zstd frame cannot hold the {size:,}-byte payload the header declares")
    frame = buf[HEADER.size:]
    try:
        content = zstandard.frame_content_size(frame)
    except zstandard.ZstdError as exc:
        raise fail(f"corrupt zstd frame header ({exc})") from None
    if content != size:
        told = "no content size" if content < 0 else f"{content:,} bytes"
        raise fail(f"the zstd frame declares {told}, the header {size:,} bytes")
    try:
        data = zstandard.ZstdDecompressor().decompress(frame, max_output_size=size, allow_extra_data=False)
    except zstandard.ZstdError as exc:
        raise fail(f"corrupt zstd frame ({exc})") from None
    if len(data) != size:
        raise fail(f"the zstd frame holds {len(data):,} bytes, the header declares {size:,}")
    return _parse(memoryview(data), n, m, bits, fail)


def _parse(data: memoryview, n: int, m: int, bits: int, fail) -> Strands:
    pos = 0
    counts, pos = _unshuffle(data, pos, n, "<u4")
    widths, pos = _unshuffle(data, pos, n, "<f4")
    off, pos = _unshuffle(data, pos, 3 * n, "<f4")
    scale, pos = _unshuffle(data, pos, 3 * n, "<f4")
    roots, pos = _unshuffle(data, pos, 3 * n, "<u2")
    deltas, pos = _unshuffle(data, pos, 3 * (m - n), _delta_dtype(bits))
    counts = counts.astype(np.int64)
    if counts.min() < 2:
        i = int(np.argmin(counts))
        raise fail(f"curve {i} has {int(counts[i])} points (each needs at least 2)")
    if int(counts.sum()) != m:
        raise fail(f"the curves' point counts sum to {int(counts.sum()):,}, the header declares {m:,} points")
    if not (np.isfinite(widths).all() and (widths > 0).all()):
        raise fail("a curve width is not a finite positive number")
    off = off.reshape(3, n).T.astype(np.float64)
    scale = scale.reshape(3, n).T.astype(np.float64)
    if not np.isfinite(off).all():
        raise fail("a curve offset is not finite")
    if not (np.isfinite(scale).all() and (scale >= 0).all()):
        raise fail("a curve scale is not a finite number >= 0")
    starts = np.zeros(n, np.int64)
    np.cumsum(counts[:-1], out=starts[1:])
    d = np.empty((m, 3), np.int64)
    rest = np.ones(m, bool)
    rest[starts] = False
    d[starts] = roots.reshape(3, n).T
    d[rest] = deltas.reshape(3, m - n).T
    c = np.cumsum(d, axis=0)
    q = c - np.repeat(c[starts] - d[starts], counts, axis=0)
    top = (1 << bits) - 1
    if q.min() < 0 or q.max() > top:
        raise fail(f"a quantized coordinate falls outside [0, {top}] (corrupt deltas)")
    pts = np.repeat(off, counts, axis=0) + q * np.repeat(scale, counts, axis=0)
    if not (np.abs(pts) <= np.finfo(np.float32).max).all():
        raise fail("a decoded point is not finite (offset + q scale overflows float32)")
    pts = pts.astype(np.float32)
    try:
        return Strands(pts, counts.astype(np.int32), widths=widths)
    except FhmError as exc:  # pragma: no cover - every field was checked above
        raise fail(exc.message) from None


def step(hair: Strands, bits: int) -> np.ndarray:
    """(N, 3) float32 per-curve quantization step of :func:`encode` (the stored ``scale``), for every strand.

    Decoded coordinates are within ``step / 2`` of the input on each axis (plus float32 rounding of
    the decoded value), when the strands are not resampled. Zero on an axis where a curve has no extent.
    """
    hair = _check_hair(hair)
    bits = _check_bits(bits)
    starts = np.ascontiguousarray(hair.offsets[:-1])
    return _frame(hair.flat_points.astype(np.float64), starts, bits)[1]


def quantized(hair: Strands, *, bits: int = 10, keep: float = 1.0, points: int | None = None,
              seed: int = 0) -> dict:
    """The quantized representation of ``hair`` and what it costs (parameters as :func:`encode`).

    Returns
    -------
    dict
        ``representation`` ("quantized"), ``parameters`` (``bits``, ``keep``, ``points``),
        ``values`` (stored numbers counted as the paper counts them: 3 quantized coordinates per
        point, and per curve 1 count + 3 offsets + 3 scales + 1 width; header fields are not
        counted), ``bytes`` (the encoded size) and ``hair`` (the decoded Strands).
    """
    blob = encode(hair, bits=bits, keep=keep, points=points, seed=seed)
    back = decode(blob, source="<quantized>")
    return {
        "representation": "quantized",
        "parameters": {"bits": int(bits), "keep": float(keep), "points": None if points is None else int(points)},
        "values": 3 * back.n_points + 8 * back.n_strands,
        "bytes": len(blob),
        "hair": back,
    }


def for_budget(hair: Strands, target_bytes: int, *, bits: int = 10, points: int | None = None,
               seed: int = 0) -> dict:
    """:func:`quantized` with the largest ``keep`` whose encoding fits in ``target_bytes``.

    Searches the number of kept strands k in [1, N] (``keep = k / N``) on the real encoded size,
    by bracketing steps that alternate linear interpolation and bisection. The kept subsets are
    nested, so the size grows with k (monotone enough for the search).

    Returns
    -------
    dict
        :func:`quantized`'s dict plus ``target_bytes`` and ``over_budget``: True when even one
        strand does not fit (the one-strand encoding is returned).
    """
    hair = _check_hair(hair)
    target = _check_int("target_bytes", target_bytes, 1)
    bits = _check_bits(bits)
    points = _check_points(points)
    seed = _check_int("seed", seed, 0)
    n = hair.n_strands

    sizes: dict[int, int] = {}

    def size(k: int) -> int:
        if k not in sizes:
            sizes[k] = len(encode(hair, bits=bits, keep=k / n, points=points, seed=seed))
        return sizes[k]

    over = False
    if size(n) <= target:
        best = n
    elif n == 1 or size(1) > target:
        best, over = 1, size(1) > target
    else:
        lo, hi = 1, n  # size(lo) <= target < size(hi)
        interpolate = True
        while hi - lo > 1:
            if interpolate and size(hi) > size(lo):
                mid = lo + int((target - size(lo)) * (hi - lo) / (size(hi) - size(lo)))
            else:
                mid = (lo + hi) // 2
            mid = min(max(mid, lo + 1), hi - 1)
            interpolate = not interpolate
            if size(mid) <= target:
                lo = mid
            else:
                hi = mid
        best = lo
    out = quantized(hair, bits=bits, keep=best / n, points=points, seed=seed)
    out["target_bytes"] = target
    out["over_budget"] = over
    return out
