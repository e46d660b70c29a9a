"""Round trips through real Blender 5.0.1 (issue 16, item 5), on files real Blender wrote or read.

tests/data/blender holds Blender's own hair export (``blender_hair.usda``) and what Blender's USD
importer made of fhm's files (``*.import.json``, written by tests/blender/make_round_trips.py with
``bpy==5.0.1`` in its own interpreter). The tests here need no Blender: they check that fhm still
writes the files Blender read, and that Blender read them right. The last test re-runs Blender
itself and is skipped when there is none (``FHM_BLENDER_PYTHON``, or /work/bpyenv).
"""

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd, UsdGeom

import usd_exporters

HERE = Path(__file__).parent
DATA = HERE / "data" / "blender"
sys.path.insert(0, str(HERE / "blender"))

import make_round_trips as M  # noqa: E402
import run as blender  # noqa: E402


def _report(name: str) -> dict:
    return json.loads((DATA / f"{name}.import.json").read_text())


def _curves_object(report: dict, name: str) -> dict:
    objs = [o for o in report["objects"] if o["type"] == "CURVES" and o["name"] == name]
    assert len(objs) == 1, [o["name"] for o in report["objects"]]
    return objs[0]


def _attribute(obj: dict, name: str) -> dict:
    found = [a for a in obj["curves"]["attributes"] if a["name"] == name]
    assert found, f"Blender made no attribute {name!r}"
    return found[0]


def _first(attr: dict) -> np.ndarray:
    v = np.array(attr["first_values"], np.float64)
    return v.reshape(-1, attr["components"]) if attr["components"] > 1 else v


def _prim_arrays(stage: Usd.Stage, path: str) -> dict:
    prim = stage.GetPrimAtPath(path)
    c = UsdGeom.BasisCurves(prim)
    out = {"points": np.array(c.GetPointsAttr().Get(), np.float64), "widths": np.array(c.GetWidthsAttr().Get()),
           "counts": np.array(c.GetCurveVertexCountsAttr().Get())}
    for pv in UsdGeom.PrimvarsAPI(prim).GetPrimvarsWithValues():
        out[pv.GetPrimvarName()] = np.array(pv.Get(), np.float64)
    return out


def _same_file(committed: Path, fresh: Path) -> None:
    """The file fhm writes today holds what the committed one (the one Blender read) holds."""
    a, b = Usd.Stage.Open(str(committed)), Usd.Stage.Open(str(fresh))
    assert UsdGeom.GetStageUpAxis(a) == UsdGeom.GetStageUpAxis(b) == "Z"
    for path in ("/Groom/Hair", "/Groom/Guides"):
        if not a.GetPrimAtPath(path):
            assert not b.GetPrimAtPath(path)
            continue
        x, y = _prim_arrays(a, path), _prim_arrays(b, path)
        assert x.keys() == y.keys()
        for k in x:
            np.testing.assert_array_equal(x[k], y[k], err_msg=f"{path} {k}")


def test_fhm_still_writes_the_files_blender_read(tmp_path):
    fresh = usd_exporters.export(M.paper_groom(), tmp_path / "p.usdc", target="blender")
    _same_file(DATA / "fhm_paper.blender.usdc", fresh)
    fresh = usd_exporters.export(M.blender_hair(DATA), tmp_path / "b.usdc", target="blender")
    _same_file(DATA / "blender_hair.fhm.blender.usdc", fresh)


def test_blender_reads_fhms_groom_with_every_bundle_attribute_on_its_curves():
    report = _report("fhm_paper.blender")
    stage = Usd.Stage.Open(str(DATA / "fhm_paper.blender.usdc"))
    groom = M.paper_groom()
    for name, path, n in (("Hair", "/Groom/Hair", groom.total_hairs), ("Guides", "/Groom/Guides", groom.n_bundles)):
        obj = _curves_object(report, name)
        usd = _prim_arrays(stage, path)
        assert obj["curves"]["curves"] == n and obj["curves"]["points"] == len(usd["points"])
        assert obj["curves"]["curve_types"] == {"POLY": n}  # linear curves: Blender's poly curves
        np.testing.assert_allclose(obj["matrix_world"], np.eye(4))
        offsets = np.concatenate([[0], np.cumsum(usd["counts"])])
        for i, pts in enumerate(obj["curves"]["first_curves_world_positions"]):  # Z up, metres: as written
            np.testing.assert_allclose(pts, usd["points"][offsets[i]:offsets[i + 1]], atol=1e-7)
        radius = _first(_attribute(obj, "radius"))
        assert _attribute(obj, "radius")["domain"] == "POINT"
        np.testing.assert_allclose(radius, usd["widths"][:len(radius)] / 2, rtol=1e-6)  # diameters read as such
    guides = _curves_object(report, "Guides")
    for primvar in ("fhm:branchCount", "fhm:thickness", "fhm:randomness", "fhm:scalpDirection", "fhm:seed"):
        attr = _attribute(guides, primvar)
        assert attr["domain"] == "CURVE" and attr["length"] == groom.n_bundles
    np.testing.assert_array_equal(_first(_attribute(guides, "fhm:branchCount")), groom.branch_count[:8])
    np.testing.assert_allclose(_first(_attribute(guides, "fhm:thickness")), groom.thickness[:8], rtol=1e-6)
    assert (_first(_attribute(guides, "fhm:seed")) == groom.seed).all()
    # the scalp directions, in Blender's Z-up world, point away from the head as the roots do
    dirs = _first(_attribute(guides, "fhm:scalpDirection"))
    roots = _prim_arrays(stage, "/Groom/Guides")["points"].reshape(groom.n_bundles, -1, 3)[: len(dirs), 0]
    c = groom.head.ellipsoid_center
    out = roots - np.array([c[0], -c[2], c[1]])
    cos = (out / np.linalg.norm(out, axis=1, keepdims=True) * dirs).sum(axis=1)
    here = groom.guides[: len(dirs), 0] - c
    want = (here / np.linalg.norm(here, axis=1, keepdims=True) * groom.scalp_direction[: len(dirs)]).sum(axis=1)
    np.testing.assert_allclose(cos, want, atol=1e-5)
    assert cos.mean() > 0.8


def test_blender_hair_through_fhm_comes_back_to_blender_as_the_same_hair():
    own = _curves_object(_report("blender_hair"), "Hair")  # Blender reading its own export
    back = _curves_object(_report("blender_hair.fhm.blender"), "Hair")  # Blender reading fhm's re-export of it
    assert back["curves"]["curves"] == own["curves"]["curves"] == 200
    assert back["curves"]["curve_types"] == {"POLY": 200}  # fhm evaluated the catmullRom curves to polylines
    for a, b in zip(own["curves"]["first_curves_world_positions"], back["curves"]["first_curves_world_positions"]):
        a, b = np.array(a), np.array(b)
        assert len(b) == (len(a) - 1) * M.SAMPLES + 1  # pinned catmullRom: one segment per control interval
        np.testing.assert_allclose(b[::M.SAMPLES], a, atol=1e-6)  # ... that passes through its control points
    r_own, r_back = _first(_attribute(own, "radius")), _first(_attribute(back, "radius"))
    np.testing.assert_allclose(r_back[0], r_own[0], rtol=1e-6)  # the root radius survives
    np.testing.assert_allclose(r_back[::M.SAMPLES][:2], r_own[:2], rtol=1e-5)
    assert {a["name"] for a in back["curves"]["attributes"]} >= {"position", "radius", "fhm:bundleId", "fhm:isGuide"}


@pytest.mark.skipif(blender.blender_python() is None, reason="no Blender (bpy) interpreter: FHM_BLENDER_PYTHON")
def test_real_blender_reads_todays_export_as_the_committed_report(tmp_path):
    fresh = usd_exporters.export(M.paper_groom(), tmp_path / "p.usdc", target="blender")
    now = blender.dump_import(fresh, tmp_path / "p.import.json")
    then = _report("fhm_paper.blender")
    for name in ("Hair", "Guides"):
        a, b = _curves_object(now, name), _curves_object(then, name)
        assert a["curves"]["curves"] == b["curves"]["curves"] and a["curves"]["points"] == b["curves"]["points"]
        np.testing.assert_allclose(np.concatenate(a["curves"]["first_curves_world_positions"]),
                                   np.concatenate(b["curves"]["first_curves_world_positions"]), atol=1e-7)
        assert [(x["name"], x["domain"]) for x in a["curves"]["attributes"]] == \
            [(x["name"], x["domain"]) for x in b["curves"]["attributes"]]
