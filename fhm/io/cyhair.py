"""Cem Yuksel's cyHair ``.hair`` format: reading and writing.

Layout (little-endian), as documented with Yuksel's hair models (cemyuksel.com/research/hairmodels):

==========  ======  ==========================================================================
byte        type    field
==========  ======  ==========================================================================
0           char4   signature ``HAIR``
4           uint32  hair count H
8           uint32  point count M
12          uint32  array flags: 1 segments, 2 points, 4 thickness, 8 transparency, 16 colours
16          uint32  default segments per hair (used when there is no segments array)
20          float   default thickness
24          float   default transparency
28          float3  default colour
40          char88  free-form information
128         ...     the arrays present, in flag order: uint16 segments[H], float points[3M],
                    float thickness[M], float transparency[M], float colours[3M]
==========  ======  ==========================================================================

A hair of ``s`` segments has ``s + 1`` points; ``M`` must equal the sum. Thickness is read as the
hair diameter (fhm's widths). Transparency and colour are validated but not kept: fhm's Strands
carry neither. The format records no units and no up axis; fhm keeps the coordinates as they
are unless asked to scale them or to turn Z-up into Y-up (``scale=``, ``z_up=``).
"""

from __future__ import annotations

import os
import struct
from pathlib import Path

import numpy as np

from ..errors import FileFormatError, LimitError, ValidationError
from ..model import DEFAULT_HAIR_WIDTH, Strands, limits
from ._binary import atomic_write_bytes, check_scale, read_file

HEADER_SIZE = 128
SIGNATURE = b"HAIR"
SEGMENTS, POINTS, THICKNESS, TRANSPARENCY, COLORS = 1, 2, 4, 8, 16
KNOWN_FLAGS = SEGMENTS | POINTS | THICKNESS | TRANSPARENCY | COLORS
_HEADER = struct.Struct("<4sIIIIff3f88s")
assert _HEADER.size == HEADER_SIZE

_Z_UP_TO_Y_UP = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], np.float64)


def read_hair(path: str | os.PathLike, *, scale: float = 1.0, z_up: bool = False) -> Strands:
    """Read a cyHair file as Strands.

    Parameters
    ----------
    path : the .hair file
    scale : multiply coordinates and thickness by this (e.g. 0.01 for centimetres -> metres)
    z_up : rotate Z-up coordinates to fhm's Y-up

    Raises FileFormatError naming the byte offset of the first problem (truncation, sizes that
    disagree with the header, unknown flags, NaN points, non-positive thickness), and LimitError
    for counts over fhm's caps. Every count of the header is checked against the caps and the
    file's size before anything of that size is allocated.
    """
    name = str(path)
    scale = check_scale(scale, name)
    data = read_file(path)
    if len(data) < HEADER_SIZE:
        raise FileFormatError(f"truncated: the cyHair header needs {HEADER_SIZE} bytes, the file has {len(data)}",
                              file=name)
    sig, hairs, points, flags, d_segments, d_thickness, d_transparency, *rest = _HEADER.unpack_from(data)
    if sig != SIGNATURE:
        raise FileFormatError(f"not a cyHair file: signature at byte 0 is {sig!r}, expected {SIGNATURE!r}", file=name)
    if flags & ~KNOWN_FLAGS:
        raise FileFormatError(f"unknown array flags 0x{flags & ~KNOWN_FLAGS:x} at byte 12 (known: 0x{KNOWN_FLAGS:x})",
                              file=name)
    if not flags & POINTS:
        raise FileFormatError("the file has no points array (flag 2 at byte 12 is clear)", file=name)
    if hairs == 0:
        raise FileFormatError("hair count at byte 4 is 0: no hair", file=name)
    if hairs > limits.MAX_HAIRS or points > limits.MAX_POINTS:
        raise LimitError(f"header claims {hairs:,} hairs and {points:,} points (bytes 4-11), over fhm's caps",
                         file=name)
    offset = HEADER_SIZE

    def take(count: int, dtype: str, what: str) -> np.ndarray:
        nonlocal offset
        nbytes = count * np.dtype(dtype).itemsize
        if offset + nbytes > len(data):
            raise FileFormatError(f"truncated: the {what} array spans bytes {offset}-{offset + nbytes - 1}, "
                                  f"the file has {len(data)} bytes", file=name)
        arr = np.frombuffer(data, dtype, count, offset)
        start = offset
        offset += nbytes
        return arr, start

    if flags & SEGMENTS:
        segments, seg_at = take(hairs, "<u2", "segments")
        segments = segments.astype(np.int64)
    else:
        if d_segments < 1:
            raise FileFormatError(f"no segments array and the default segment count at byte 16 is {d_segments}",
                                  file=name)
        # every hair has the default count: check the sizes it implies before allocating per hair
        implied = hairs * (d_segments + 1)
        if implied != points:
            raise FileFormatError(f"the header's point count (byte 8) is {points:,} but {hairs:,} hairs of the "
                                  f"default {d_segments:,} segments (byte 16) have {implied:,} points", file=name)
        per_point = 12 + 4 * bool(flags & THICKNESS) + 4 * bool(flags & TRANSPARENCY) + 12 * bool(flags & COLORS)
        if HEADER_SIZE + per_point * points > len(data):
            take(3 * points, "<f4", "points")  # says which array does not fit
            raise FileFormatError(f"truncated: the header's {points:,} points need {per_point * points:,} bytes of "
                                  f"arrays after byte {HEADER_SIZE - 1}, the file has {len(data)} bytes", file=name)
        segments, seg_at = np.full(hairs, d_segments, np.int64), 16
    if (segments < 1).any():
        i = int(np.flatnonzero(segments < 1)[0])
        raise FileFormatError(f"hair {i} has no segments (byte {seg_at + 2 * i}); fhm needs at least 2 points per "
                              "hair", file=name)
    counts = segments + 1
    if int(counts.sum()) != points:
        raise FileFormatError(f"the header's point count (byte 8) is {points:,} but the segments add up to "
                              f"{int(counts.sum()):,} points", file=name)
    xyz, xyz_at = take(3 * points, "<f4", "points")
    xyz = xyz.reshape(-1, 3)
    bad = ~np.isfinite(xyz).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise FileFormatError(f"point {i} at byte {xyz_at + 12 * i} is {xyz[i].tolist()}: NaN or inf", file=name)
    if flags & THICKNESS:
        widths, w_at = take(points, "<f4", "thickness")
    else:
        widths, w_at = np.full(points, d_thickness if d_thickness > 0 else DEFAULT_HAIR_WIDTH, np.float32), 20
    bad = ~np.isfinite(widths) | (widths <= 0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        where = w_at + 4 * i if flags & THICKNESS else w_at
        raise FileFormatError(f"thickness {widths[i]} at byte {where} must be positive", file=name)
    if flags & TRANSPARENCY:
        take(points, "<f4", "transparency")
    if flags & COLORS:
        take(3 * points, "<f4", "colour")
    if offset != len(data):
        raise FileFormatError(f"{len(data) - offset} unexpected bytes after byte {offset - 1}: the header and the "
                              "arrays it announces end there", file=name)
    p = xyz.astype(np.float64)
    if z_up:
        p = p @ _Z_UP_TO_Y_UP
    try:
        with np.errstate(over="ignore", invalid="ignore"):  # a scale that overflows is reported by the model
            pts, w = (p * scale).astype(np.float32), (widths * np.float32(scale)).astype(np.float32)
        return Strands(pts, counts, widths=w)
    except ValidationError as exc:
        raise exc.located(file=name) from None


def write_hair(strands: Strands, path: str | os.PathLike, *, info: str = "written by fhm") -> Path:
    """Write Strands as a cyHair file (segments, points and thickness arrays), atomically.

    Coordinates are written as they are (fhm: metres, Y up). Each hair must have at most
    65,536 points (segment counts are uint16).
    """
    path = Path(path)
    segments = strands.counts.astype(np.int64) - 1
    if segments.max() > 0xFFFF:
        i = int(np.argmax(segments))
        raise FileFormatError(f"hair {i} has {segments[i] + 1} points; cyHair allows at most 65,536", file=str(path))
    header = _HEADER.pack(SIGNATURE, strands.n_strands, strands.n_points, SEGMENTS | POINTS | THICKNESS,
                          int(segments[0]), float(strands.widths[0]), 0.0, 0.0, 0.0, 0.0,
                          info.encode("utf-8")[:87])
    body = b"".join([header, segments.astype("<u2").tobytes(), strands.flat_points.astype("<f4").tobytes(),
                     strands.widths.astype("<f4").tobytes()])
    atomic_write_bytes(path, body)
    return path
