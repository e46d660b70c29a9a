"""Sanity checks of a usdc crate's sizes, before USD reads the file (pure Python, no pxr).

USD trusts the counts a crate stores: a flipped byte in an array's element count, a section's
entry count or a compressed size makes it allocate - and zero-fill - that much memory before it
finds out that the data is not there (a 110 KB file took 17 GB and 78 s to fail). These checks
read the table of contents, the first words of the structural sections and the element count of
every array and vector value the fields refer to (one level into time samples), and refuse
counts that no file of this size can hold.

Layout (USD's ``crateFile.cpp``): an 88-byte bootstrap (``PXR-USDC``, version, table-of-contents
offset); the table of contents lists the sections (name, start, size); FIELDS holds, for every
field, an 8-byte value rep (type, array / inlined / compressed bits, 48-bit payload = offset of the
value); an array value starts with its element count (uint64 since version 0.7, uint32 before;
preceded by a uint32 rank before 0.5).

Anything these checks do not understand is left to USD: they only refuse what is certainly corrupt.
"""

from __future__ import annotations

import os
import struct

from ..errors import FileFormatError

MAGIC = b"PXR-USDC"
BOOTSTRAP = 88
SECTIONS = (b"TOKENS", b"STRINGS", b"FIELDS", b"FIELDSETS", b"PATHS", b"SPECS")
MAX_RATIO = 1024
"""Most elements a crate may store per byte: USD's integer coding (>= 2 bits an element) under LZ4
(at most 255:1) cannot beat it. Counts are bounded by this times the file's size."""

_PAYLOAD = (1 << 48) - 1
_TIME_SAMPLES = 46
_VECTORS = {40, 41, 48, 49, 50}  # PathVector, TokenVector, DoubleVector, LayerOffsetVector, StringVector
_DICTIONARY = 31  # count, then per entry a string index (4 bytes) and a value offset (8 bytes)
_VARIANT_SELECTIONS = 45  # count, then pairs of string indexes
_LIST_OPS = {32: 4, 33: 4, 34: 4, 35: 0, 36: 4, 37: 8, 38: 4, 39: 8, 55: 0}
"""List-op value types (token, string, path, reference, int, int64, uint, uint64, payload) and the bytes
of one item (0: of varying size). A list op is a header byte and then up to six item lists (explicit,
added, prepended, appended, deleted, ordered), each a uint64 count and its items."""
_LIST_OP_BITS = (2, 4, 32, 64, 8, 16)
_MAX_SAMPLE_REPS = 10_000_000
_FLOATS = {7: 2, 8: 4, 9: 8}  # Half, Float, Double: element bytes
_MIN_COMPRESSED = 16  # USD stores shorter arrays uncompressed
_CHUNK = 1 << 20


class _Corrupt(Exception):
    pass


def check(path: str | os.PathLike) -> None:
    """Raise FileFormatError when ``path`` is a usdc crate whose stored sizes cannot be right."""
    name = str(path)
    try:
        with open(path, "rb") as f:
            _check(f, os.fstat(f.fileno()).st_size)
    except _Corrupt as exc:
        raise FileFormatError(f"not a readable USD file: a corrupt usdc crate ({exc})", file=name) from None
    except OSError as exc:
        raise FileFormatError(f"cannot read: {exc.strerror or exc}", file=name) from None


def _read(f, at: int, n: int, size: int) -> bytes:
    if at < 0 or at + n > size:
        raise _Corrupt(f"it refers to bytes {at}..{at + n}, outside the file's {size:,} bytes")
    f.seek(at)
    return f.read(n)


def _u64(f, at: int, size: int) -> int:
    return struct.unpack("<Q", _read(f, at, 8, size))[0]


def _check(f, size: int) -> None:
    head = f.read(BOOTSTRAP)
    if len(head) < BOOTSTRAP or head[:8] != MAGIC:
        return  # not a crate: USD says what it is
    version = tuple(head[8:11])
    (toc,) = struct.unpack_from("<Q", head, 16)
    if not BOOTSTRAP <= toc <= size - 8:
        raise _Corrupt(f"its table of contents is at byte {toc}, outside the file's {size:,} bytes")
    n = _u64(f, toc, size)
    if n > 64 or toc + 8 + 32 * n > size:
        raise _Corrupt(f"its table of contents at byte {toc} lists {n} sections")
    table = _read(f, toc + 8, 32 * n, size)
    sections = {}
    for i in range(n):
        label, start, length = struct.unpack_from("<16sqq", table, 32 * i)
        label = label.rstrip(b"\0")
        if start < BOOTSTRAP or length < 0 or start + length > size:
            raise _Corrupt(f"section {i} spans bytes {start}..{start + length}, outside the file's {size:,} bytes")
        sections[label] = (start, length)
    for label in SECTIONS:
        if label in sections:
            _check_section(f, label, *sections[label], size, version)
    if version >= (0, 4, 0) and b"FIELDS" in sections:
        for rep in _field_reps(f, *sections[b"FIELDS"], size):
            _check_value(f, rep, size, version, nested=False)


def _check_section(f, label: bytes, start: int, length: int, size: int, version: tuple) -> None:
    if length < 8:
        return
    name = label.decode("ascii")
    count = _u64(f, start, size)
    if count > MAX_RATIO * length:
        raise _Corrupt(f"its {name} section claims {count:,} entries in {length:,} bytes")
    if version < (0, 4, 0) or length < 24:
        return
    if label == b"TOKENS":  # count, uncompressed size, compressed size, LZ4 data
        raw, packed = _u64(f, start + 8, size), _u64(f, start + 16, size)
        if packed > length or raw > 255 * length + 64:
            raise _Corrupt(f"its TOKENS section claims {raw:,} bytes of tokens compressed to {packed:,}, in "
                           f"{length:,} bytes")
    elif label == b"FIELDS":  # count, compressed token indexes (size + data), compressed reps (size + data)
        packed = _u64(f, start + 8, size)
        reps_at = start + 16 + packed
        if packed > length or (reps_at + 8 <= start + length and _u64(f, reps_at, size) > length):
            raise _Corrupt(f"its FIELDS section claims compressed sizes beyond its {length:,} bytes")
    elif label == b"PATHS":  # count, then the count of encoded paths
        encoded = _u64(f, start + 8, size)
        if encoded > MAX_RATIO * length:
            raise _Corrupt(f"its PATHS section claims {encoded:,} encoded paths in {length:,} bytes")


def _field_reps(f, start: int, length: int, size: int) -> list[int]:
    """The value rep of every field (empty when the section cannot be decoded: USD will say why)."""
    count = _u64(f, start, size)
    packed = _u64(f, start + 8, size)
    reps_at = start + 16 + packed
    if reps_at + 8 > start + length:
        return []
    reps_size = _u64(f, reps_at, size)
    if reps_at + 8 + reps_size > start + length:
        return []
    data = decompress(_read(f, reps_at + 8, reps_size, size), 8 * count)
    if data is None or len(data) != 8 * count:
        return []
    return list(struct.unpack(f"<{count}Q", data))


def _check_value(f, rep: int, size: int, version: tuple, *, nested: bool) -> None:
    payload = rep & _PAYLOAD
    kind = (rep >> 48) & 0xFF
    is_array, inlined = rep >> 63 & 1, rep >> 62 & 1
    if inlined or payload == 0:
        return
    if is_array:
        at = payload + (4 if version < (0, 5, 0) else 0)
        if version >= (0, 7, 0):
            count = _u64(f, at, size)
        else:
            count = struct.unpack("<I", _read(f, at, 4, size))[0]
        if count > MAX_RATIO * size:
            raise _Corrupt(f"the array value at byte {payload} claims {count:,} elements; the file has {size:,} bytes")
        if kind in _FLOATS and rep >> 61 & 1 and version >= (0, 6, 0) and count >= _MIN_COMPRESSED:
            _check_lookup_table(f, at + (8 if version >= (0, 7, 0) else 4), count, _FLOATS[kind], payload, size)
    elif kind in _VECTORS:
        count = _u64(f, payload, size)
        if 4 * count > size:
            raise _Corrupt(f"the list value at byte {payload} claims {count:,} elements; the file has {size:,} bytes")
    elif kind in (_DICTIONARY, _VARIANT_SELECTIONS):
        count = _u64(f, payload, size)
        if (12 if kind == _DICTIONARY else 8) * count > size:
            what = "dictionary" if kind == _DICTIONARY else "variant selection"
            raise _Corrupt(f"the {what} value at byte {payload} claims {count:,} entries; the file has {size:,} bytes")
    elif kind in _LIST_OPS:
        _check_list_op(f, payload, _LIST_OPS[kind], size)
    elif kind == _TIME_SAMPLES and not nested:
        jump = struct.unpack("<q", _read(f, payload, 8, size))[0]
        times_at = payload + jump
        _check_value(f, _u64(f, times_at, size), size, version, nested=True)
        jump = struct.unpack("<q", _read(f, times_at + 8, 8, size))[0]
        values_at = times_at + 8 + jump
        n = _u64(f, values_at, size)
        if 8 * n > size or n > _MAX_SAMPLE_REPS:
            raise _Corrupt(f"the time samples at byte {payload} claim {n:,} values; the file has {size:,} bytes")
        reps = struct.unpack(f"<{n}Q", _read(f, values_at + 8, 8 * n, size))
        for value in set(reps):
            _check_value(f, value, size, version, nested=True)


def _check_list_op(f, at: int, itemsize: int, size: int) -> None:
    """Every item count of the list op at byte ``at`` must fit in the file (USD resizes a vector to it)."""
    (header,) = _read(f, at, 1, size)
    at += 1
    for bit in _LIST_OP_BITS:
        if not header & bit:
            continue
        count = _u64(f, at, size)
        if max(itemsize, 1) * count > size:
            raise _Corrupt(f"the list op value at byte {at} claims {count:,} items; the file has {size:,} bytes")
        if not itemsize:
            return  # items of varying size: the next list cannot be found without decoding them
        at += 8 + itemsize * count


def _check_lookup_table(f, at: int, count: int, itemsize: int, payload: int, size: int) -> None:
    """A compressed float array stored as a lookup table and indexes (code 't'): every index must be
    in the table. USD does not check them: an index out of range reads outside the table (SIGSEGV)."""
    code = _read(f, at, 1, size)
    if code != b"t":
        return  # 'i': integers, nothing to look up (and anything else USD reports itself)
    (entries,) = struct.unpack("<I", _read(f, at + 1, 4, size))
    where = f"the compressed array at byte {payload}"
    if entries == 0 or entries > count or at + 5 + entries * itemsize > size:
        raise _Corrupt(f"{where} has a lookup table of {entries:,} values for {count:,} elements")
    ints_at = at + 5 + entries * itemsize
    packed = _u64(f, ints_at, size)
    if packed > size or packed * 255 * 4 < count:
        raise _Corrupt(f"{where} claims {count:,} elements compressed to {packed:,} bytes")
    encoded = decompress(_read(f, ints_at + 8, packed, size), 4 + (2 * count + 7) // 8 + 4 * count)
    if encoded is None:
        return  # USD reports undecodable data itself (and then reads no index)
    top = _max_index(encoded, count)
    if top is None:
        raise _Corrupt(f"{where}: its {count:,} indexes need more data than it holds")
    if top >= entries:
        raise _Corrupt(f"{where} has an index {top:,} into a lookup table of {entries:,} values")


def _max_index(encoded: bytes, count: int) -> int | None:
    """The largest of ``count`` uint32s in USD's integer coding (a common delta, 2-bit codes, then
    8/16/32-bit deltas), or None when ``encoded`` is too short for them."""
    import numpy as np

    n_codes = (2 * count + 7) // 8
    if len(encoded) < 4 + n_codes:
        return None
    raw = np.frombuffer(encoded, np.uint8)
    (common,) = struct.unpack_from("<i", encoded, 0)
    shifts = np.array([0, 2, 4, 6], np.uint8)
    nbytes = np.array([0, 1, 2, 4], np.int64)
    at = 4 + n_codes  # next delta byte
    value = 0  # the running sum, as USD's int32 (wrapping)
    top = 0
    for start in range(0, count, _CHUNK):
        n = min(_CHUNK, count - start)
        first = start // 4
        codes = ((raw[4 + first:4 + (start + n + 3) // 4, None] >> shifts) & 3).reshape(-1)[start - 4 * first:][:n]
        sizes = nbytes[codes]
        offsets = at + np.cumsum(sizes) - sizes
        at += int(sizes.sum())
        if at > len(encoded):
            return None
        deltas = np.full(n, common, np.int64)
        for code, width, dtype in ((1, 1, "<i1"), (2, 2, "<i2"), (3, 4, "<i4")):
            pick = codes == code
            if pick.any():
                cols = raw[offsets[pick, None] + np.arange(width)]
                deltas[pick] = np.ascontiguousarray(cols).view(dtype).reshape(-1)
        values = (value + np.cumsum(deltas)) % 2**32
        value = int(values[-1])
        top = max(top, int(values.max()))
    return top


def decompress(data: bytes, limit: int) -> bytes | None:
    """USD's TfFastCompression (a chunk-count byte, then LZ4 blocks) of at most ``limit`` bytes, or None."""
    if not data:
        return None
    chunks = data[0]
    if chunks == 0:
        return _lz4(data, 1, len(data), limit)
    out = bytearray()
    at = 1
    for _ in range(chunks):
        if at + 4 > len(data):
            return None
        (n,) = struct.unpack_from("<i", data, at)
        at += 4
        if n < 0 or at + n > len(data):
            return None
        part = _lz4(data, at, at + n, limit - len(out))
        if part is None:
            return None
        out += part
        at += n
    return bytes(out)


def _lz4_length(src: bytes, i: int, end: int, n: int) -> tuple[int, int]:
    """An LZ4 length whose 4-bit field is ``n``: 15 continues in bytes of 255 until one is smaller.
    Returns (length, next index), the index -1 when the block ends inside it."""
    if n != 15:
        return n, i
    while True:
        if i >= end:
            return n, -1
        b = src[i]
        i += 1
        n += b
        if b != 255:
            return n, i


def _lz4(src: bytes, i: int, end: int, limit: int) -> bytes | None:
    """One LZ4 block (``src[i:end]``) of at most ``limit`` bytes, or None when it is malformed."""
    out = bytearray()
    while i < end:
        token = src[i]
        i += 1
        literals, i = _lz4_length(src, i, end, token >> 4)
        if i < 0:
            return None
        if i + literals > end or len(out) + literals > limit:
            return None
        out += src[i:i + literals]
        i += literals
        if i >= end:
            break  # the last sequence has literals only
        if i + 2 > end:
            return None
        offset = src[i] | src[i + 1] << 8
        i += 2
        if offset == 0 or offset > len(out):
            return None
        length, i = _lz4_length(src, i, end, token & 15)
        if i < 0:
            return None
        length += 4
        if len(out) + length > limit:
            return None
        start = len(out) - offset
        if length <= offset:
            out += out[start:start + length]
        else:
            pattern = bytes(out[start:])
            out += (pattern * (length // offset + 1))[:length]
    return bytes(out)

