"""fhm.compare.quantized: per-curve quantized strands, zstd-coded (round trip, bounds, budget, hostile input)."""

from __future__ import annotations

import struct
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
import zstandard

import fhm.io
from fhm.compare.quantized import HEADER, MAGIC, VERSION, decode, encode, for_budget, quantized, step
from fhm.errors import FileFormatError, ValidationError
from fhm.model import Strands, limits

TRESSFX = Path(__file__).parent / "data" / "tressfx"


def random_hair(seed: int, n: int = 60) -> Strands:
    """Random-walk strands of mixed point counts (flat points + counts) and per-point widths."""
    rng = np.random.default_rng(seed)
    counts = rng.integers(2, 30, n)
    roots = rng.normal(0.0, 0.1, (n, 3)) + np.array([0.0, 1.5, 0.0])
    steps = rng.normal(0.0, 0.005, (int(counts.sum()), 3))
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    steps[starts] = roots
    total = np.cumsum(steps, axis=0)
    pts = total - np.repeat(total[starts] - steps[starts], counts, axis=0)   # cumulative sum within each strand
    widths = rng.uniform(1e-5, 1e-4, len(pts)).astype(np.float32)
    return Strands(pts.astype(np.float32), counts, widths=widths)


def slack(hair: Strands) -> float:
    """Float32 rounding allowance: a few ulps of the largest coordinate magnitude."""
    return 4 * float(np.finfo(np.float32).eps) * float(np.abs(hair.flat_points).max()) + 1e-12


def max_error(a: Strands, b: Strands) -> float:
    return float(np.abs(a.flat_points.astype(np.float64) - b.flat_points).max())


def assert_within_half_step(orig: Strands, back: Strands, bits: int) -> None:
    bound = np.repeat(step(orig, bits).astype(np.float64), orig.counts, axis=0) / 2 + slack(orig)
    err = np.abs(back.flat_points.astype(np.float64) - orig.flat_points)
    assert (err <= bound).all(), float((err - bound).max())


# -- round trip -------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("bits", [1, 6, 10, 16])
def test_round_trip_within_half_step(seed, bits):
    hair = random_hair(seed)
    back = decode(encode(hair, bits=bits))
    assert isinstance(back, Strands)
    assert back.n_strands == hair.n_strands
    np.testing.assert_array_equal(back.counts, hair.counts)
    assert_within_half_step(hair, back, bits)
    mean_w = np.add.reduceat(hair.widths.astype(np.float64), hair.offsets[:-1]) / hair.counts
    np.testing.assert_allclose(np.add.reduceat(back.widths.astype(np.float64), back.offsets[:-1]) / back.counts,
                               mean_w, rtol=1e-6)


def test_uniform_hair_round_trip():
    hair = Strands(np.random.default_rng(5).normal(size=(40, 12, 3)).astype(np.float32), widths=3e-5)
    back = decode(encode(hair))
    assert back.is_uniform and back.points.shape == (40, 12, 3)
    assert_within_half_step(hair, back, 10)
    np.testing.assert_allclose(back.widths, 3e-5, rtol=1e-6)


def test_step_is_extent_over_levels():
    hair = random_hair(7)
    ext = np.maximum.reduceat(hair.flat_points, hair.offsets[:-1]) - np.minimum.reduceat(hair.flat_points,
                                                                                         hair.offsets[:-1])
    s = step(hair, 10)
    assert s.shape == (hair.n_strands, 3) and s.dtype == np.float32
    np.testing.assert_allclose(s, ext / 1023, rtol=1e-5)


def test_more_bits_is_more_precise_and_costs_more_bytes():
    hair = random_hair(11, n=200)
    errors = {b: max_error(hair, decode(encode(hair, bits=b))) for b in (4, 16)}
    assert errors[4] > 1000 * errors[16]
    sizes = [len(encode(hair, bits=b)) for b in (2, 4, 8, 12, 16)]
    assert sizes == sorted(sizes) and len(set(sizes)) == len(sizes)


def test_degenerate_curves_round_trip_exactly():
    still = np.full((5, 3), [0.25, -1.5, 3.0], np.float32)            # all points equal: scale 0 on every axis
    flat = np.array([[0, 2, 7], [1, 2, 7], [3, 2, 7]], np.float32)    # only x varies
    other = np.random.default_rng(0).normal(size=(4, 3)).astype(np.float32)
    hair = Strands(np.concatenate([still, flat, other]), [5, 3, 4])
    s = step(hair, 10)
    assert (s[0] == 0).all() and (s[1, 1:] == 0).all() and (s[1, 0] > 0)
    back = decode(encode(hair, bits=10))
    np.testing.assert_array_equal(back.strand(0), still)
    np.testing.assert_array_equal(back.strand(1)[:, 1:], flat[:, 1:])
    assert_within_half_step(hair, back, 10)


def test_decoded_hair_has_no_head_or_bundles():
    back = decode(encode(random_hair(0)))
    assert back.head is None and (back.bundle_id == -1).all() and not back.is_guide.any()


# -- determinism and subsets ------------------------------------------------------------------------------------------

def test_encoding_is_deterministic():
    hair = random_hair(3)
    assert encode(hair) == encode(hair)
    assert encode(hair, keep=0.5, seed=4) == encode(hair, keep=0.5, seed=4)
    assert encode(hair, keep=1.0, seed=1) == encode(hair, keep=1.0, seed=2)   # every strand: the seed is unused


def matched_originals(hair: Strands, back: Strands, bits: int) -> list[int]:
    """For each decoded strand, the index of the one original strand it reproduces within the bound."""
    s = step(hair, bits).astype(np.float64)
    out = []
    for j in range(back.n_strands):
        b = back.strand(j).astype(np.float64)
        hits = [i for i in range(hair.n_strands) if hair.counts[i] == len(b)
                and (np.abs(b - hair.strand(i)) <= s[i] / 2 + slack(hair)).all()]
        assert len(hits) == 1, (j, hits)
        out.append(hits[0])
    return out


def test_different_seed_keeps_a_different_subset():
    hair = random_hair(2, n=80)
    a = matched_originals(hair, decode(encode(hair, keep=0.5, seed=0)), 10)
    b = matched_originals(hair, decode(encode(hair, keep=0.5, seed=1)), 10)
    assert len(a) == len(b) == 40 and a != b


@pytest.mark.parametrize("n", [80, 81, 7])
def test_keep_a_quarter(n):
    hair = random_hair(9, n=n)
    back = decode(encode(hair, keep=0.25, seed=3))
    assert back.n_strands == max(1, int(np.floor(0.25 * n + 0.5)))
    idx = matched_originals(hair, back, 10)
    assert idx == sorted(set(idx))       # distinct, in their original order
    np.testing.assert_array_equal(back.counts, hair.counts[idx])


def test_tiny_keep_keeps_one_strand():
    hair = random_hair(1)
    assert decode(encode(hair, keep=1e-9)).n_strands == 1


def test_larger_keep_keeps_a_superset():
    hair = random_hair(4, n=50)
    small = set(matched_originals(hair, decode(encode(hair, keep=0.2, seed=8)), 10))
    large = set(matched_originals(hair, decode(encode(hair, keep=0.6, seed=8)), 10))
    assert small < large


def test_resampled_points():
    from fhm.fit import resample

    hair = random_hair(6, n=30)
    back = decode(encode(hair, points=8))
    assert (back.counts == 8).all() and back.n_strands == 30
    ref = Strands(resample(hair, 8).astype(np.float32))
    assert max_error(ref, back) <= float(step(ref, 10).max()) / 2 + 1e-5


# -- quantized() and for_budget() -------------------------------------------------------------------------------------

def test_quantized_dict():
    hair = random_hair(0)
    r = quantized(hair, bits=12, keep=0.5, seed=2)
    assert r["representation"] == "quantized"
    assert r["parameters"] == {"bits": 12, "keep": 0.5, "points": None}
    assert r["bytes"] == len(encode(hair, bits=12, keep=0.5, seed=2))
    back = r["hair"]
    assert isinstance(back, Strands) and back.n_strands == 30
    assert r["values"] == 3 * back.n_points + 8 * back.n_strands


def test_for_budget_fits_and_is_monotone():
    hair = random_hair(12, n=150)
    full = len(encode(hair))
    keeps = []
    for target in (full // 8, full // 4, full // 2, (3 * full) // 4, full - 1, full, 10 * full):
        r = for_budget(hair, target)
        assert r["bytes"] <= target and not r["over_budget"]
        assert r["bytes"] == len(encode(hair, keep=r["parameters"]["keep"]))
        keeps.append(r["parameters"]["keep"])
    assert keeps == sorted(keeps)
    assert keeps[-1] == 1.0 and keeps[0] < 0.25


def test_for_budget_over_budget():
    hair = random_hair(13)
    r = for_budget(hair, 10)
    assert r["over_budget"] and r["hair"].n_strands == 1 and r["bytes"] > 10


# -- real hair --------------------------------------------------------------------------------------------------------

def test_real_hair_ponytail():
    hair = fhm.io.load(TRESSFX / "ponytail_tail.tfx")
    blob = encode(hair, bits=10)
    assert len(blob) / hair.n_points < 6        # float32 xyz is 12
    back = decode(blob)
    np.testing.assert_array_equal(back.counts, hair.counts)
    assert_within_half_step(hair, back, 10)


# -- validation -------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize(("kwargs", "attribute"), [
    ({"bits": 0}, "bits"), ({"bits": 17}, "bits"), ({"bits": 10.0}, "bits"), ({"bits": True}, "bits"),
    ({"keep": 0}, "keep"), ({"keep": 1.5}, "keep"), ({"keep": float("nan")}, "keep"), ({"keep": "all"}, "keep"),
    ({"points": 1}, "points"), ({"points": 4.0}, "points"), ({"seed": -1}, "seed"),
])
def test_bad_parameters(kwargs, attribute):
    hair = random_hair(0, n=5)
    for fn in (encode, quantized):
        with pytest.raises(ValidationError) as exc:
            fn(hair, **kwargs)
        assert exc.value.attribute == attribute and "\n" not in str(exc.value)


def test_bad_hair_and_budget():
    with pytest.raises(ValidationError) as exc:
        encode(np.zeros((2, 4, 3), np.float32))
    assert exc.value.attribute == "hair"
    with pytest.raises(ValidationError) as exc:
        step("hair", 10)
    assert exc.value.attribute == "hair"
    with pytest.raises(ValidationError) as exc:
        step(random_hair(0), 0)
    assert exc.value.attribute == "bits"
    with pytest.raises(ValidationError) as exc:
        for_budget(random_hair(0), 0)
    assert exc.value.attribute == "target_bytes"


# -- hostile input ----------------------------------------------------------------------------------------------------

def refused(blob, match: str | None = None) -> FileFormatError:
    with pytest.raises(FileFormatError, match=match) as exc:
        decode(blob, source="hair.fhmq")
    msg = str(exc.value)
    assert msg.startswith("hair.fhmq: ") and "\n" not in msg and exc.value.file == "hair.fhmq"
    return exc.value


def shuffle(a, dtype) -> bytes:
    b = np.ascontiguousarray(a, dtype=dtype).reshape(-1)
    return np.ascontiguousarray(b.view(np.uint8).reshape(-1, b.dtype.itemsize).T).tobytes()


def hand_made(counts, widths, offset, scale, roots, deltas, bits=10, **header) -> bytes:
    """A blob built from the documented layout, independently of encode()."""
    payload = b"".join([shuffle(counts, "<u4"), shuffle(widths, "<f4"), shuffle(np.asarray(offset).T, "<f4"),
                        shuffle(np.asarray(scale).T, "<f4"), shuffle(np.asarray(roots).T, "<u2"),
                        shuffle(np.asarray(deltas).T, "<i2" if bits <= 15 else "<i4")])
    frame = zstandard.ZstdCompressor(level=3).compress(payload)
    fields = dict(magic=MAGIC, version=VERSION, bits=bits, reserved=0, n=len(counts), m=int(np.sum(counts)),
                  size=len(payload), frame=len(frame))
    fields.update(header)
    return HEADER.pack(*fields.values()) + frame


def good_fields():
    # two curves: 3 points and 2 points
    return dict(counts=[3, 2], widths=[1e-4, 2e-4], offset=[[0, 0, 0], [1, 1, 1]], scale=[[0.5, 0, 1], [1, 1, 1]],
                roots=[[1, 0, 2], [3, 4, 5]], deltas=[[1, 0, 1], [-2, 0, 0], [1, 1, 1]])


def test_hand_made_blob_decodes_as_documented():
    back = decode(hand_made(**good_fields()))
    np.testing.assert_array_equal(back.counts, [3, 2])
    np.testing.assert_allclose(back.flat_points, [[0.5, 0, 2], [1, 0, 3], [0, 0, 3], [4, 5, 6], [5, 6, 7]])
    np.testing.assert_allclose(back.widths, [1e-4] * 3 + [2e-4] * 2, rtol=1e-6)


@pytest.mark.parametrize(("change", "match"), [
    ({"offset": [[np.nan, 0, 0], [1, 1, 1]]}, "offset"),
    ({"scale": [[np.inf, 0, 1], [1, 1, 1]]}, "scale"),
    ({"scale": [[-0.5, 0, 1], [1, 1, 1]]}, "scale"),
    ({"widths": [0, 1e-4]}, "width"),
    ({"roots": [[1, 0, 2], [3, 4, 1024]]}, "outside"),
    ({"deltas": [[1, 0, 1], [-3, 0, 0], [1, 1, 1]]}, "outside"),
    ({"offset": [[3e38, 0, 0], [1, 1, 1]], "scale": [[3e38, 0, 1], [1, 1, 1]]}, "finite"),
])
def test_refuses_bad_values(change, match):
    refused(hand_made(**{**good_fields(), **change}), match)


def test_refuses_bad_counts():
    f = good_fields()
    refused(hand_made(**{**f, "counts": [4, 1]}), "at least 2")
    refused(hand_made(**{**f, "counts": [3, 3]}, m=5), "sum")


def test_refuses_wrong_magic_and_version():
    blob = encode(random_hair(0))
    refused(b"USDC" + blob[4:], "magic")
    refused(blob[:4] + bytes([VERSION + 1]) + blob[5:], "version")
    refused(blob[:5] + bytes([17]) + blob[6:], "bits")
    refused(blob[:6] + b"\x01\x00" + blob[8:], "reserved")


def test_refuses_non_bytes():
    refused(12345, "bytes")


@pytest.mark.parametrize("cut", [0, 1, 3, 4, 10, HEADER.size - 1, HEADER.size, HEADER.size + 1, HEADER.size + 7,
                                 "half", "last"])
def test_refuses_truncated(cut):
    blob = encode(random_hair(1))
    cut = {"half": len(blob) // 2, "last": len(blob) - 1}.get(cut, cut)
    refused(blob[:cut], "truncated")


def test_refuses_trailing_data():
    refused(encode(random_hair(1)) + b"\0", "trailing")


def header(n, m, size, frame_len, bits=10) -> bytes:
    return HEADER.pack(MAGIC, VERSION, bits, 0, n, m, size, frame_len)


def test_refuses_huge_header_before_allocating():
    frame = zstandard.ZstdCompressor().compress(b"\0" * 64)
    n, m = 2**40, 2**41
    tracemalloc.start()
    try:
        err = refused(header(n, m, 38 * n + 6 * (m - n), len(frame)) + frame, "curves")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 50 * 2**20
    assert "MAX_HAIRS" in str(err)


@pytest.mark.parametrize(("n", "m", "match"), [
    (0, 0, "no curves"),
    (1, limits.MAX_POINTS + 1, "MAX_POINTS"),
    (5, 9, "at least 2"),
])
def test_refuses_bad_header_counts(n, m, match):
    frame = zstandard.ZstdCompressor().compress(b"\0" * 64)
    refused(header(n, m, 38 * n + 6 * max(m - n, 0), len(frame)) + frame, match)


def test_refuses_sizes_that_do_not_add_up():
    blob = encode(random_hair(2))
    _, _, bits, _, n, m, size, frame_len = HEADER.unpack_from(blob)
    frame = blob[HEADER.size:]
    refused(header(n, m, size + 2, frame_len, bits) + frame, "payload")
    refused(header(n, m + 1, size + 6, frame_len, bits) + frame, "zstd frame declares")
    # a frame without a content size is refused before decompressing
    stream = zstandard.ZstdCompressor(write_content_size=False).compress(b"\0" * size)
    refused(header(n, m, size, len(stream), bits) + stream, "content size")
    # a frame declaring the right size, but holding too little
    short = zstandard.ZstdCompressor().compress(b"\0" * (size - 1))
    refused(header(n, m, size, len(short), bits) + short)


def test_refuses_or_survives_byte_flips():
    blob = bytearray(encode(random_hair(3, n=40), bits=12))
    rng = np.random.default_rng(0)
    outcomes = {"refused": 0, "decoded": 0}
    for _ in range(200):
        bad = bytearray(blob)
        for _ in range(int(rng.integers(1, 4))):
            bad[int(rng.integers(HEADER.size, len(bad)))] ^= 1 << int(rng.integers(0, 8))
        try:
            back = decode(bytes(bad))
        except FileFormatError as exc:
            assert "\n" not in str(exc)
            outcomes["refused"] += 1
        else:
            assert isinstance(back, Strands)
            outcomes["decoded"] += 1
    assert outcomes["refused"] > 0


def test_header_layout_is_documented():
    blob = encode(random_hair(0, n=10), bits=9)
    assert HEADER.size == 40 and blob[:4] == MAGIC
    magic, version, bits, reserved, n, m, size, frame_len = struct.unpack_from("<4sBBHQQQQ", blob)
    hair = random_hair(0, n=10)
    assert (version, bits, reserved, n, m) == (VERSION, 9, 0, 10, hair.n_points)
    assert size == 38 * n + 6 * (m - n) and frame_len == len(blob) - 40
    assert zstandard.frame_content_size(blob[40:]) == size
