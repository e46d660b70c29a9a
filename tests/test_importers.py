"""Importers for real hair: cyHair .hair (read + write) and TressFX .tfx 3 and 4."""

import struct
from pathlib import Path

import numpy as np
import pytest

import fhm
from fhm.cli import main
from fhm.errors import FileFormatError
from fhm.io.cyhair import read_hair, write_hair
from fhm.io.tfx import read_tfx

from grooms import random_strands

DATA = Path(__file__).resolve().parent / "data" / "tressfx"
PONYTAILS = {"ponytail_front_top.tfx": 876, "ponytail_side.tfx": 3066, "ponytail_back.tfx": 517,
             "ponytail_tail.tfx": 255}


# -- TressFX -----------------------------------------------------------------------------------
@pytest.mark.parametrize("name,strands", sorted(PONYTAILS.items()))
def test_real_tressfx_ponytails(name, strands):
    s = fhm.io.load(DATA / name)
    assert s.n_strands == strands and s.points.shape == (strands, 16, 3)
    assert s.is_guide.all() and (s.bundle_id == np.arange(strands)).all()
    raw = (DATA / name).read_bytes()
    first = np.frombuffer(raw, "<f4", 3, 296)
    np.testing.assert_allclose(s.points[0, 0], first * 0.01, rtol=1e-6)
    seg = np.linalg.norm(np.diff(s.points, axis=1), axis=-1)
    assert 0.001 < np.median(seg) < 0.1  # centimetre data became metres: segments of a few cm


def _tfx4(points: np.ndarray, *, version=4.0, offset=0) -> bytes:
    n, v = points.shape[:2]
    header = bytearray(160)
    struct.pack_into("<fIII", header, 0, version, n, v, offset)
    xyzw = np.concatenate([points, np.ones((n, v, 1))], axis=-1).astype("<f4")
    pad = b"" if offset in (0, 160) else b"\0" * (offset - 160)
    return bytes(header) + pad + xyzw.tobytes()


def test_tressfx4_hand_made(tmp_path):
    pts = np.random.default_rng(0).normal(size=(5, 8, 3))
    (tmp_path / "a.tfx").write_bytes(_tfx4(pts))
    np.testing.assert_allclose(read_tfx(tmp_path / "a.tfx", scale=1.0).points, pts, rtol=1e-6)
    (tmp_path / "b.tfx").write_bytes(_tfx4(pts, offset=192))  # positions after a gap, found by offset
    np.testing.assert_allclose(read_tfx(tmp_path / "b.tfx", scale=1.0).points, pts, rtol=1e-6)


@pytest.mark.parametrize("mutate,words", [
    (lambda b: struct.pack("<f", 2.0) + b[4:], "unknown TressFX version 2.0 at byte 0"),
    (lambda b: struct.pack("<f", 5.5) + b[4:], "unknown TressFX version 5.5 at byte 0"),
    (lambda b: b[:-10], "truncated: 255 strands x 16 vertices need positions at bytes 296-49255"),
    (lambda b: b[:100], "header needs 296 bytes"),
    (lambda b: b[:4] + struct.pack("<I", 300) + b[8:], "need positions at bytes 296-57895"),
    (lambda b: b[:8] + struct.pack("<I", 1) + b[12:], "at byte 8 is 1"),
    (lambda b: b[:144] + struct.pack("<I", 100) + b[148:], "offset at byte 144 is 100"),
    (lambda b: b[:296 + 12 * 17] + struct.pack("<f", float("nan")) + b[296 + 12 * 17 + 4:],
     "vertex 17 (strand 1) at byte 500"),
])
def test_broken_tressfx(tmp_path, mutate, words):
    path = tmp_path / "broken.tfx"
    path.write_bytes(mutate((DATA / "ponytail_tail.tfx").read_bytes()))
    with pytest.raises(FileFormatError) as err:
        read_tfx(path)
    assert words in str(err.value) and str(path) in str(err.value)


# -- cyHair ------------------------------------------------------------------------------------
def _cyhair(segments, points, *, flags=None, thickness=None, transparency=None, colors=None, d_segments=0,
            d_thickness=1.0, hairs=None, point_count=None, signature=b"HAIR"):
    """A .hair file built byte by byte from the format's documentation (not by fhm's writer)."""
    arrays = [(1, None if segments is None else np.asarray(segments, "<u2")), (2, points), (4, thickness),
              (8, transparency), (16, colors)]
    if flags is None:
        flags = sum(bit for bit, a in arrays if a is not None)
    n_hairs = hairs if hairs is not None else (len(segments) if segments is not None else 1)
    n_points = point_count if point_count is not None else len(points)
    head = struct.pack("<4sIIIIff3f88s", signature, n_hairs, n_points, flags, d_segments, d_thickness, 0.0,
                       0.0, 0.0, 0.0, b"hand made")
    body = b"".join(np.asarray(a, "<u2" if bit == 1 else "<f4").tobytes() for bit, a in arrays if a is not None)
    return head + body


def test_cyhair_hand_made_with_all_arrays(tmp_path):
    rng = np.random.default_rng(1)
    segs = [3, 1, 5]
    pts = rng.normal(size=(sum(segs) + 3, 3))
    thick = rng.uniform(0.1, 0.5, len(pts))
    path = tmp_path / "all.hair"
    path.write_bytes(_cyhair(segs, pts, thickness=thick, transparency=np.zeros(len(pts)),
                             colors=np.ones((len(pts), 3))))
    s = fhm.io.load(path)
    np.testing.assert_array_equal(s.counts, [4, 2, 6])
    np.testing.assert_array_equal(s.flat_points, pts.astype(np.float32))
    np.testing.assert_array_equal(s.widths, thick.astype(np.float32))


def test_cyhair_defaults_from_header(tmp_path):
    pts = np.arange(24, dtype=float).reshape(8, 3)
    path = tmp_path / "defaults.hair"
    path.write_bytes(_cyhair(None, pts, d_segments=3, d_thickness=0.25, hairs=2))
    s = read_hair(path)
    np.testing.assert_array_equal(s.counts, [4, 4])
    assert (s.widths == np.float32(0.25)).all()


def test_cyhair_scale_and_z_up(tmp_path):
    path = tmp_path / "z.hair"
    path.write_bytes(_cyhair([1], np.array([[0, 0, 0], [0, 0, 30.0]]), thickness=np.array([0.01, 0.01])))
    s = read_hair(path, scale=0.01, z_up=True)
    np.testing.assert_allclose(s.flat_points, [[0, 0, 0], [0, 0.3, 0]], atol=1e-7)
    np.testing.assert_allclose(s.widths, 1e-4, rtol=1e-6)


@pytest.mark.parametrize("ragged", [True, False])
def test_cyhair_write_read_round_trip(tmp_path, ragged):
    s = random_strands(np.random.default_rng(2), ragged=ragged)
    t = read_hair(write_hair(s, tmp_path / "rt.hair"))
    assert t.flat_points.tobytes() == s.flat_points.tobytes()
    assert t.counts.tobytes() == s.counts.tobytes() and t.widths.tobytes() == s.widths.tobytes()


def test_cyhair_written_file_matches_the_documented_layout(tmp_path):
    s = fhm.Strands(np.arange(18, dtype=float).reshape(6, 3), [2, 4], widths=[1.0, 2.0])
    raw = write_hair(s, tmp_path / "w.hair").read_bytes()
    sig, hairs, points, flags = struct.unpack_from("<4sIII", raw, 0)
    assert (sig, hairs, points, flags) == (b"HAIR", 2, 6, 1 | 2 | 4)
    np.testing.assert_array_equal(np.frombuffer(raw, "<u2", 2, 128), [1, 3])
    np.testing.assert_array_equal(np.frombuffer(raw, "<f4", 18, 132), np.arange(18))
    np.testing.assert_array_equal(np.frombuffer(raw, "<f4", 6, 132 + 72), [1, 1, 2, 2, 2, 2])
    assert len(raw) == 128 + 4 + 72 + 24


PTS = np.zeros((6, 3))


@pytest.mark.parametrize("content,words", [
    (b"HAIR" + b"\0" * 20, "header needs 128 bytes, the file has 24"),
    (_cyhair([2, 1], PTS[:5], signature=b"HAIX"), "signature at byte 0 is b'HAIX'"),
    (_cyhair([2, 1], PTS[:5], flags=1 | 2 | 64), "unknown array flags 0x40 at byte 12"),
    (_cyhair([2, 1], PTS[:5], flags=1), "no points array"),
    (_cyhair([2, 1], PTS[:5], point_count=6), "point count (byte 8) is 6 but the segments add up to 5"),
    (_cyhair([2, 1], PTS[:5])[:-4], "points array spans bytes 132-191, the file has 188 bytes"),
    (_cyhair([2, 1], PTS[:5]) + b"\0\0", "2 unexpected bytes after byte 191"),
    (_cyhair([2, 0, 1], PTS[:6]), "hair 1 has no segments (byte 130)"),
    (_cyhair([2, 1], PTS[:5], thickness=np.array([1, 1, -1, 1, 1.0])), "thickness -1.0 at byte 200"),
    (_cyhair([2, 1], np.array([[0, 0, 0]] * 3 + [[np.nan, 0, 0]] + [[0, 0, 0]])), "point 3 at byte 168"),
    (_cyhair([2, 1], PTS[:5], hairs=0), "hair count at byte 4 is 0"),
])
def test_broken_cyhair(tmp_path, content, words):
    path = tmp_path / "broken.hair"
    path.write_bytes(content)
    with pytest.raises(FileFormatError) as err:
        read_hair(path)
    assert words in str(err.value)


# -- CLI ---------------------------------------------------------------------------------------
def test_fhm_import_tfx_and_hair(tmp_path, capsys):
    out = tmp_path / "ponytail.usdc"
    assert main(["import", str(DATA / "ponytail_back.tfx"), "-o", str(out)]) == 0
    s = fhm.io.load(out)
    assert s.n_strands == 517 and s.is_guide.all()
    hair = write_hair(s, tmp_path / "p.hair")
    assert main(["import", str(hair), "-o", str(tmp_path / "p.usda"), "--scale", "100"]) == 0
    np.testing.assert_allclose(fhm.io.load(tmp_path / "p.usda").flat_points, s.flat_points * 100, rtol=1e-6)


def test_fhm_import_broken_file_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.tfx"
    bad.write_bytes(b"\0" * 8)
    assert main(["import", str(bad), "-o", str(tmp_path / "o.usda")]) == 2
    assert capsys.readouterr().err.startswith(f"error: {bad}: truncated")
    assert not (tmp_path / "o.usda").exists()
