"""AMD TressFX ``.tfx`` guide hair, versions 3 and 4 (reading).

TressFX 3 (little-endian, 296-byte header): float32 version (3.0) at byte 0, uint32 strand count
at 4, uint32 vertices per strand at 8, uint32 follow hairs per guide at 12, both-ends-immovable
flag at 16, reserved words, then at byte 144 the byte offset of the float3 positions (0 means
right after the header).

TressFX 4 (160-byte header): float32 version (4.x) at 0, strand count at 4, vertices per strand
at 8, then at byte 12 the byte offset of the float4 positions (x, y, z, w; w is dropped).

Every strand of a .tfx file is a TressFX *guide* (TressFX grows its follow hairs from it at run
time, its own bundle scheme), so the strands come back with ``is_guide = True`` and
``bundle_id`` = the strand index. TressFX content is in centimetres with Y up; ``scale`` (default
0.01) converts to fhm's metres.
"""

from __future__ import annotations

import os
import struct

import numpy as np

from ..errors import FileFormatError, LimitError, ValidationError
from ..model import Strands, limits
from ._binary import check_scale, read_file

V3_HEADER = 296
V4_HEADER = 160


def read_tfx(path: str | os.PathLike, *, scale: float = 0.01) -> Strands:
    """Read a TressFX 3 or 4 file as Strands (see the module docstring).

    Raises FileFormatError naming the byte offset for unknown versions, truncated files and
    counts or offsets that disagree with the file's size (checked, with fhm's caps, before any
    array is allocated).
    """
    name = str(path)
    scale = check_scale(scale, name)
    data = read_file(path)
    if len(data) < 12:
        raise FileFormatError(f"truncated: {len(data)} bytes, not even a TressFX header", file=name)
    version, strands, per_strand = struct.unpack_from("<fII", data, 0)
    if version == 3.0:
        header, stride = V3_HEADER, 12
        offset_at = 144
    elif 4.0 <= version < 5.0:
        header, stride = V4_HEADER, 16
        offset_at = 12
    else:
        raise FileFormatError(f"unknown TressFX version {version!r} at byte 0: fhm reads versions 3.0 and 4.x",
                              file=name)
    if len(data) < header:
        raise FileFormatError(f"truncated: the TressFX {version:g} header needs {header} bytes, the file has "
                              f"{len(data)}", file=name)
    if strands == 0:
        raise FileFormatError("strand count at byte 4 is 0: no hair", file=name)
    if per_strand < 2:
        raise FileFormatError(f"vertices per strand at byte 8 is {per_strand}; a strand needs at least 2", file=name)
    if strands > limits.MAX_HAIRS or strands * per_strand > limits.MAX_POINTS:
        raise LimitError(f"header claims {strands:,} strands of {per_strand:,} vertices (bytes 4-11), over fhm's caps",
                         file=name)
    (offset,) = struct.unpack_from("<I", data, offset_at)
    if offset == 0:
        offset = header
    if offset < header:
        raise FileFormatError(f"the positions offset at byte {offset_at} is {offset}, inside the {header}-byte header",
                              file=name)
    n = strands * per_strand
    end = offset + n * stride
    if end > len(data):
        raise FileFormatError(f"truncated: {strands:,} strands x {per_strand} vertices need positions at bytes "
                              f"{offset}-{end - 1}, the file has {len(data)} bytes", file=name)
    pos = np.frombuffer(data, "<f4", n * (stride // 4), offset).reshape(n, stride // 4)[:, :3]
    bad = ~np.isfinite(pos).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise FileFormatError(f"vertex {i} (strand {i // per_strand}) at byte {offset + stride * i} is "
                              f"{pos[i].tolist()}: NaN or inf", file=name)
    try:
        with np.errstate(over="ignore", invalid="ignore"):  # a scale that overflows is reported by the model
            pts = (pos.astype(np.float64) * scale).astype(np.float32).reshape(strands, per_strand, 3)
        return Strands(pts, bundle_id=np.arange(strands), is_guide=np.ones(strands, bool))
    except ValidationError as exc:
        raise exc.located(file=name) from None
