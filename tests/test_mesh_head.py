"""Mesh heads: loading and cleaning, the scalp region, blue-noise roots, the signed distance field, grooms."""

import time
import warnings
from pathlib import Path

import numpy as np
import pymeshlab
import pytest
from numba import njit

import fhm.io
from fhm.cli import main
from fhm.errors import FhmError, FhmWarning, FileFormatError, LimitError, ValidationError
from fhm.generate import mesh_groom, sample_mesh_roots, signed_distance_field
from fhm.generate._kernels import sdf_lookup
from fhm.generate.mesh_scalp import load_scalp_mask
from fhm.model import Head, load_head
from fhm.model.mesh import face_areas, signed_volume, vertex_normals

import naive

HEAD = Path(__file__).parent / "data" / "heads" / "head.ply"


def _save(tmp_path, name, v, f):
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=np.asarray(v, np.float64), face_matrix=np.asarray(f, np.int32)))
    out = tmp_path / name
    ms.save_current_mesh(str(out))
    return out


def _obj(tmp_path, name, v, f):
    out = tmp_path / name
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in np.asarray(v, np.float64).tolist()]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(f)]
    out.write_text("\n".join(lines) + "\n")
    return out


@pytest.fixture(scope="module")
def head():
    return load_head(HEAD)


@pytest.fixture(scope="module")
def sdf(head):
    return signed_distance_field(head)


# -- loading -------------------------------------------------------------------------------------
def test_the_test_head_is_closed_outward_and_keeps_the_file_order(head):
    raw = pymeshlab.MeshSet()
    raw.load_new_mesh(str(HEAD))
    assert np.array_equal(head.vertices, raw.current_mesh().vertex_matrix().astype(np.float32))
    assert len(head.faces) == 5120 and not head.is_ellipsoid
    assert signed_volume(head) > 0
    # every face appears with each edge once in each direction: closed and coherently oriented
    e = np.concatenate([head.faces[:, [0, 1]], head.faces[:, [1, 2]], head.faces[:, [2, 0]]])
    assert len({tuple(x) for x in e}) == len(e) and {tuple(x) for x in e} == {tuple(x) for x in e[:, ::-1]}
    n = vertex_normals(head)
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0)
    out = naive.winding_number(head.vertices[::40] + 1e-3 * n[::40], head.vertices, head.faces)
    assert (out < 0.01).all()  # 1 mm along the normal is outside
    size = head.vertices.max(0) - head.vertices.min(0)
    assert 0.15 < size.max() < 0.25 and HEAD.stat().st_size < 200_000


@pytest.mark.parametrize("suffix", [".obj", ".stl"])
def test_every_format_loads_the_same_head(head, tmp_path, suffix):
    path = _save(tmp_path, "head" + suffix, head.vertices, head.faces)
    other = load_head(path)
    assert len(other.vertices) == len(head.vertices) and len(other.faces) == len(head.faces)
    assert signed_volume(other) == pytest.approx(signed_volume(head), rel=1e-5)
    assert face_areas(other).sum() == pytest.approx(face_areas(head).sum(), rel=1e-5)


def test_a_triangle_soup_turned_inside_out_is_merged_and_turned_outward(head, tmp_path):
    f = head.faces.astype(np.int64)
    soup_v = head.vertices[f.reshape(-1)]
    soup_f = np.arange(3 * len(f)).reshape(-1, 3)[:, ::-1]  # every face inward, no shared vertices
    soup_f[::3] = soup_f[::3, ::-1]  # and a third of them outward: incoherent
    got = load_head(_obj(tmp_path, "soup.obj", soup_v, soup_f))
    assert len(got.vertices) == len(head.vertices) and len(got.faces) == len(head.faces)
    assert signed_volume(got) == pytest.approx(signed_volume(head), rel=1e-5)


def test_zero_area_faces_and_holes_are_repaired_with_a_warning(head, tmp_path):
    f = np.concatenate([head.faces[10:], [[0, 0, 1]]])  # a hole (10 faces) and a degenerate face
    with pytest.warns(FhmWarning, match="closed 1 hole"):
        got = load_head(_obj(tmp_path, "holey.obj", head.vertices, f))
    assert signed_volume(got) == pytest.approx(signed_volume(head), rel=0.01)
    f = got.faces
    assert not ((f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 2] == f[:, 0])).any()  # the degenerate face
    sdf = signed_distance_field(got)  # hole caps may hold zero-area slivers: the field stays finite
    assert np.isfinite(sdf.grid).all() and sdf.distance([[0.0, 0.0, 0.0]])[0] < -0.05


def test_a_head_in_centimetres_warns_to_scale_it(head, tmp_path):
    path = _save(tmp_path, "cm.ply", head.vertices * 100, head.faces)
    with pytest.warns(FhmWarning, match="assumes metres.*scale it"):
        load_head(path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        scaled = load_head(path, scale=0.01)
    assert np.allclose(scaled.vertices, head.vertices, atol=1e-6)


def _bad_files(tmp_path, head):
    d = tmp_path
    (d / "empty.obj").write_bytes(b"")
    (d / "garbage.ply").write_bytes(b"this is not a mesh\n")
    (d / "garbage.stl").write_bytes(b"solid x\nfacet nonsense\n")
    (d / "points.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    (d / "nan.obj").write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\nf 1 4 2\nf 2 4 3\n")
    (d / "dir.obj").mkdir()
    tri = np.zeros(2, np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]))
    tri["v"][1, 2, 0] = np.nan
    (d / "nan.stl").write_bytes(b"\0" * 80 + (2).to_bytes(4, "little") + tri.tobytes())
    (d / "short.stl").write_bytes(b"\0" * 80 + (10**6).to_bytes(4, "little") + b"\0" * 100)
    (d / "huge.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 2000000000\nproperty float x\n"
                                 b"property float y\nproperty float z\nend_header\n")
    flat = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    _obj(d, "flat.obj", flat, [[0, 1, 2], [1, 3, 2], [0, 2, 1], [1, 2, 3]])
    return {
        "missing.obj": (FileFormatError, "no such file"),
        "head.fbx": (FileFormatError, "extension .fbx"),
        "dir.obj": (FileFormatError, "not a regular file"),
        "empty.obj": (FileFormatError, "is empty"),
        "garbage.ply": (FileFormatError, "not a PLY file"),
        "garbage.stl": (FileFormatError, "cannot be read as a STL mesh"),
        "points.obj": (FileFormatError, "holds no triangles"),
        "nan.obj": (ValidationError, r"attribute 'vertices'\[2\]: .*not finite"),
        "nan.stl": (ValidationError, r"attribute 'vertices'\[1\]: triangle 1 .*not finite"),
        "short.stl": (FileFormatError, "truncated binary STL"),
        "huge.ply": (LimitError, "2,000,000,000 vertices, more than the limit"),
        "flat.obj": (FileFormatError, "encloses no volume|not a two-manifold|not closed"),
    }


def test_bad_head_files_give_one_line_errors_naming_the_file(head, tmp_path):
    for name, (cls, pattern) in _bad_files(tmp_path, head).items():
        with pytest.raises(cls, match=pattern) as info:
            load_head(tmp_path / name)
        message = str(info.value)
        assert message.startswith(str(tmp_path / name)) and "\n" not in message, message


def test_fhm_groom_reports_a_bad_head_on_one_line(tmp_path, capsys):
    (tmp_path / "garbage.ply").write_bytes(b"nothing\n")
    assert main(["groom", "--head", str(tmp_path / "garbage.ply"), "-o", str(tmp_path / "g.usdc")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and str(tmp_path / "garbage.ply") in err
    assert not (tmp_path / "g.usdc").exists()


# -- the signed distance field -----------------------------------------------------------------------
def test_sdf_matches_brute_force_on_random_points(head, sdf):
    rng = np.random.default_rng(7)
    lo, hi = sdf.bounds
    p = rng.uniform(lo, hi, (500, 3))
    near = head.vertices[rng.integers(0, len(head.vertices), 300)] + rng.normal(0, 0.004, (300, 3))
    p = np.concatenate([p, near])
    exact = naive.signed_mesh_distance(p, head.vertices, head.faces)
    d, g = sdf.lookup(p)
    assert np.abs(d - exact).max() < 0.1 * sdf.spacing  # about 0.1 mm at the default 2.1 mm spacing
    wrong = np.sign(d) != np.sign(exact)
    assert (np.abs(exact[wrong]) < 1e-4).all()
    # at grid points in the exact band the field is the brute-force distance itself
    idx = np.floor((near - sdf.origin) / sdf.spacing).astype(int)
    gp = sdf.origin + sdf.spacing * idx
    exact_g = naive.signed_mesh_distance(gp, head.vertices, head.faces)
    band = np.abs(exact_g) < 2 * sdf.spacing
    assert band.sum() > 100
    assert np.abs(sdf.grid[tuple(idx[band].T)] - exact_g[band]).max() < 1e-6
    # the gradient is the derivative of the returned distance, about unit length near the surface
    e = 1e-6
    fd = np.stack([(sdf.distance(near + e * ax) - sdf.distance(near - e * ax)) / (2 * e) for ax in np.eye(3)], 1)
    gn = sdf.lookup(near)[1]
    assert np.median(np.abs(fd - gn)) < 1e-3
    assert np.median(np.linalg.norm(gn, axis=1)) == pytest.approx(1.0, abs=0.02)


def test_sdf_of_the_ellipsoid_head_matches_the_ellipsoid():
    radii = np.array([0.075, 0.095, 0.09])
    sdf = signed_distance_field(Head.ellipsoid(radii))
    rng = np.random.default_rng(3)
    u = rng.normal(size=(4000, 3))
    x = radii * (u / np.linalg.norm(u, axis=1, keepdims=True))
    n = x / radii**2
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    delta = rng.uniform(-0.02, 0.02, len(x))  # x + delta n is exactly |delta| from the ellipsoid (|delta| < 5.9 cm)
    d, g = sdf.lookup(x + delta[:, None] * n)
    assert np.abs(d - delta).max() < 2e-4  # the 48 x 96 tessellation's chord error is 5e-5
    assert ((g * n).sum(1) / np.linalg.norm(g, axis=1)).min() > 0.99


def test_sdf_lookup_is_callable_from_numba_and_far_points_are_outside(sdf):
    @njit
    def probe(grid, origin, spacing, p):
        d, g = sdf_lookup(grid, origin, spacing, p)
        return d, g[0], g[1], g[2]

    grid, origin, spacing = sdf.arrays
    p = np.array([0.0, 0.02, 0.02])
    d, gx, gy, gz = probe(grid, origin, spacing, p)
    ref_d, ref_g = sdf.lookup(p[None])
    assert d == ref_d[0] and d < -0.05 and (gx, gy, gz) == tuple(ref_g[0])
    far = np.array([[5.0, 0.0, 0.0], [0.0, -3.0, 0.0]])
    assert (sdf.distance(far) > 2.5).all()


def test_sdf_does_not_depend_on_the_thread_count(head, sdf):
    import numba

    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        single = signed_distance_field(head)
    finally:
        numba.set_num_threads(before)
    assert np.array_equal(single.grid, sdf.grid)


# -- scalp and roots -----------------------------------------------------------------------------------
def test_roots_are_deterministic_blue_noise_on_the_surface(head):
    a = sample_mesh_roots(head, 400, np.random.default_rng(5))
    b = sample_mesh_roots(head, 400, np.random.default_rng(5))
    c = sample_mesh_roots(head, 400, np.random.default_rng(6))
    for key in ("position", "normal", "area", "face", "bary"):
        assert np.array_equal(a[key], b[key])
    assert not np.array_equal(a["position"], c["position"])
    assert naive.mesh_distance(a["position"], head.vertices, head.faces).max() < 1e-7
    assert np.allclose(np.linalg.norm(a["normal"], axis=1), 1.0)
    assert a["area"].sum() == pytest.approx(a["scalp_area"], rel=1e-12)
    # blue noise: the closest pair is far apart compared to white noise with the same density
    p = a["position"]
    dist = np.linalg.norm(p[:, None] - p[None], axis=2) + np.eye(len(p))
    spacing = np.sqrt(a["scalp_area"] / len(p))
    assert dist.min() > 0.5 * spacing
    # on the scalp: above the hairline, so none on the face
    assert (a["u"][:, 1] > -0.7).all() and not ((a["u"][:, 2] > 0.9) & (a["u"][:, 1] < 0.3)).any()


def test_a_full_mask_integrates_the_whole_area_and_the_rule_matches_the_analytic_scalp():
    from fhm.generate import scalp

    radii = np.array([0.075, 0.095, 0.09])
    ell = Head.ellipsoid(radii)
    full = sample_mesh_roots(ell, 300, np.random.default_rng(0), mask=np.ones(len(ell.vertices)))
    assert full["scalp_area"] == pytest.approx(face_areas(ell).sum(), rel=1e-12)
    assert full["area"].sum() == pytest.approx(full["scalp_area"], rel=1e-12)
    rule = sample_mesh_roots(ell, 1722, np.random.default_rng(0))
    analytic = scalp.sample_roots(radii, np.zeros(3), 1722, np.random.default_rng(0))
    assert rule["scalp_area"] == pytest.approx(analytic["scalp_area"], rel=0.02)


def test_a_vertex_mask_from_a_file_chooses_the_scalp(head, tmp_path):
    mask = (head.vertices[:, 1] > 0.03).astype(np.float64)  # the top of the head
    np.save(tmp_path / "m.npy", mask)
    (tmp_path / "m.txt").write_text("\n".join(f"{int(x)}" for x in mask))
    for name in ("m.npy", "m.txt"):
        got = load_scalp_mask(tmp_path / name, len(head.vertices))
        assert np.array_equal(got, mask)
    roots = sample_mesh_roots(head, 200, np.random.default_rng(1), mask=mask)
    assert (roots["position"][:, 1] > 0.025).all()
    (tmp_path / "short.txt").write_text("1\n0\n")
    with pytest.raises(ValidationError, match=f"{tmp_path / 'short.txt'}: attribute 'scalp_mask': .*one value per"):
        load_scalp_mask(tmp_path / "short.txt", len(head.vertices))


# -- grooms -------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def groom(head, sdf):
    return mesh_groom(head, seed=3, bundles=600, hairs=6000, sdf=sdf)


def test_a_mesh_groom_starts_outside_and_stays_outside_the_head(head, groom):
    g = groom.guides.astype(np.float64)
    roots = g[:, 0]
    exact = naive.signed_mesh_distance(roots, head.vertices, head.faces)
    assert (exact > 0).all() and np.median(exact) == pytest.approx(2e-4, rel=0.1)
    pts = g[:, :: 3].reshape(-1, 3)
    assert (naive.winding_number(pts, head.vertices, head.faces) < 0.5).all()
    n = groom.scalp_direction.astype(np.float64)
    assert ((g[:, 1] - g[:, 0]) * n).sum(1).min() > 0  # every guide leaves along its normal
    assert groom.head is head and groom.total_hairs == 6000


def test_a_mesh_groom_is_deterministic_and_its_usd_head_is_the_mesh(head, sdf, groom, tmp_path):
    again = mesh_groom(head, seed=3, bundles=600, hairs=6000, sdf=sdf)
    assert np.array_equal(again.guides, groom.guides) and np.array_equal(again.branch_count, groom.branch_count)
    back = fhm.io.load(fhm.io.save(groom, tmp_path / "g.usdc"))
    assert np.array_equal(back.head.vertices, head.vertices) and np.array_equal(back.head.faces, head.faces)
    assert not back.head.is_ellipsoid


def test_fhm_groom_on_a_head_mesh(tmp_path, capsys):
    out = tmp_path / "mesh.usda"
    assert main(["groom", "--head", str(HEAD), "--bundles", "300", "--hairs", "3000", "-o", str(out)]) == 0
    g = fhm.io.load(out)
    assert g.n_bundles == 300 and len(g.head.faces) == 5120
    assert main(["groom", "--head", str(HEAD), "--preset", "fig1", "-o", str(out)]) == 2
    assert main(["groom", "-o", str(out)]) == 2
    assert "give --preset" in capsys.readouterr().err


# -- a dense mesh ---------------------------------------------------------------------------------------
@pytest.mark.slow
def test_a_50k_triangle_head_loads_samples_and_builds_its_field_in_reasonable_time(tmp_path):
    dense = Head.ellipsoid((0.075, 0.095, 0.09), rings=158, segments=160)
    assert 50_000 <= len(dense.faces) <= 51_000
    path = _save(tmp_path, "dense.ply", dense.vertices, dense.faces)
    t = time.perf_counter()
    loaded = load_head(path)
    t_load = time.perf_counter() - t
    t = time.perf_counter()
    roots = sample_mesh_roots(loaded, 1722, np.random.default_rng(0))
    t_roots = time.perf_counter() - t
    t = time.perf_counter()
    sdf = signed_distance_field(loaded)
    t_sdf = time.perf_counter() - t
    print(f"50k triangles: load {t_load:.2f} s, 1722 roots {t_roots:.2f} s, SDF {sdf.shape} {t_sdf:.2f} s")
    assert len(loaded.faces) == len(dense.faces) and len(roots["position"]) == 1722
    assert t_load < 20 and t_roots < 20 and t_sdf < 30  # a shared 2-core machine: generous bounds
    assert (np.abs(sdf.distance(roots["position"])) < 2e-4).all()


def test_errors_are_fhm_errors():
    assert issubclass(FileFormatError, FhmError) and issubclass(LimitError, ValidationError)
