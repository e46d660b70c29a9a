"""The comparison protocol (fhm.compare.protocol), its representations at a budget and ``fhm compare``."""

import json
from pathlib import Path

import numpy as np
import pytest

import fhm
import fhm.generate
import fhm.io
from fhm.cli import main
from fhm.compare import cli as compare_cli
from fhm.compare import protocol as P
from fhm.compare import representations as R
from fhm.errors import ValidationError
from fhm.model import Strands

TFX = Path(__file__).parent / "data" / "tressfx" / "ponytail_tail.tfx"


@pytest.fixture(scope="module")
def hair() -> Strands:
    return fhm.io.load(TFX)


@pytest.fixture(scope="module")
def study(hair) -> dict:
    return P.compare(hair, name="tail", budgets=(4.0, 30.0), splits=2, image_size=32)


def _strand_set(s: Strands) -> set:
    return {s.flat_points[s.offsets[i]:s.offsets[i + 1]].tobytes() for i in range(s.n_strands)}


def test_split_gives_disjoint_halves_of_the_whole(hair):
    a, b = P.split(hair, 3)
    assert a.n_strands + b.n_strands == hair.n_strands and a.n_strands - b.n_strands in (0, 1)
    sa, sb = _strand_set(a), _strand_set(b)
    assert not sa & sb and sa | sb == _strand_set(hair)
    assert _strand_set(P.split(hair, 3)[0]) == sa and _strand_set(P.split(hair, 4)[0]) != sa
    with pytest.raises(ValidationError):
        P.split(Strands(np.zeros((1, 3, 3))), 0)


def test_subsample_draws_the_count_asked_for(hair):
    assert P.subsample(hair, 50, 0).n_strands == 50
    assert _strand_set(P.subsample(hair, 50, 0)) <= _strand_set(hair)
    more = P.subsample(hair, 400, 0)  # fewer than asked: with replacement
    assert more.n_strands == 400 and _strand_set(more) <= _strand_set(hair)
    assert P.subsample(hair, hair.n_strands, 0) is hair


def test_a_representation_that_stores_a_exactly_scores_the_floor(study):
    """The baseline (A itself, compared with B) is the floor by construction: every ratio is 1."""
    row = next(r for r in study["rows"] if r["representation"] == "strands")
    assert row["budget_ratio"] == 1.0 and row["bytes_ratio"] == 1.0
    for k in ("mean_ratio", "p95_ratio", "emd_ratio"):
        assert row[k] == pytest.approx(1.0, abs=1e-12)
    for k in ("relative_mean", "relative_p95", "relative_emd", "ssim", "flip"):
        assert row[k] == pytest.approx(study["floor"][k], abs=1e-12)


def test_every_representation_meets_its_budget(study):
    rows = [r for r in study["rows"] if r["representation"] != "strands"]
    assert {(r["representation"], r["budget_ratio"]) for r in rows} == {
        (n, b) for n in R.REPRESENTATIONS for b in (4.0, 30.0)}
    for r in rows:
        if not r["over_budget"]:
            assert r["bytes_ratio"] >= r["budget_ratio"] * (1 - 1e-9), r
        for k in ("relative_mean", "relative_p95", "relative_emd", "ssim", "flip"):
            lo, hi = r["spread"][k]
            assert lo <= r[k] <= hi and np.isfinite(r[k])
        assert 0 <= r["flip"] <= 1 and -1 <= r["ssim"] <= 1
        assert r["mean_ratio"] > 0


def test_a_smaller_budget_gives_fewer_bytes(study):
    for name in R.REPRESENTATIONS:
        small, big = (next(r for r in study["rows"] if r["representation"] == name and r["budget_ratio"] == b)
                      for b in (30.0, 4.0))
        assert small["bytes"] < big["bytes"], name


def test_largest_fitting_finds_the_largest_k():
    sizes = {k: 100 + 37 * k + (k % 3) for k in range(1, 500)}  # grows, not quite linearly
    doc = R.largest_fitting(lambda k: {"bytes": sizes[k], "k": k}, 5000, 499)
    assert doc["k"] == max(k for k, s in sizes.items() if s <= 5000) and not doc["over_budget"]
    assert R.largest_fitting(lambda k: {"bytes": sizes[k], "k": k}, 50, 499)["over_budget"]
    assert R.largest_fitting(lambda k: {"bytes": sizes[k], "k": k}, 10**9, 499)["k"] == 499


def test_fractional_shape_stores_the_modes(hair):
    doc = R.for_budget("fractional-shape", hair, R.strands(hair)["bytes"] / 10)
    assert doc["parameters"]["shape_rank"] == R.SHAPE_RANK
    assert doc["hair"].n_strands == hair.n_strands
    plain = R.for_budget("fractional", hair, R.strands(hair)["bytes"] / 10)
    assert plain["parameters"]["bundles"] >= doc["parameters"]["bundles"]  # the modes cost bundles


def test_the_table_names_every_row(study):
    text = P.table(study)
    assert "Floor (half A against half B)" in text
    assert text.count("\n| ") == len(study["rows"]) + 1  # header + rows


def test_bad_arguments_are_validation_errors(hair):
    for kwargs, attr in [(dict(budgets=(0.5,)), "budgets"), (dict(splits=0), "splits"),
                         (dict(representations=["zip"]), "representations")]:
        with pytest.raises(ValidationError) as err:
            P.compare(hair, **kwargs)
        assert err.value.attribute == attr


# -- the command ---------------------------------------------------------------------------------
def test_cli_choices_match_the_registry():
    assert compare_cli.REPRESENTATION_CHOICES == tuple(R.REPRESENTATIONS)


def test_fhm_compare_writes_the_documented_json(tmp_path, capfd):
    out = tmp_path / "c.json"
    code = main(["compare", str(TFX), "--budget", "10", "--splits", "1", "--image-size", "0",
                 "--representation", "fractional", "--representation", "quantized", "--json", str(out)])
    stdout, stderr = capfd.readouterr()
    assert code == 0, stderr
    assert "| 10x |" in stdout and f"wrote {out}" in stdout
    doc = json.loads(out.read_text())
    (entry,) = doc["inputs"]
    assert entry["input"] == str(TFX) and entry["strands"] == 255
    assert set(entry["floor"]) >= {"relative_mean", "relative_p95", "relative_emd"}
    assert {r["representation"] for r in entry["rows"]} == {"strands", "fractional", "quantized"}
    for r in entry["rows"]:
        assert set(r) >= {"representation", "budget_ratio", "values", "bytes", "bytes_ratio", "relative_mean",
                          "relative_p95", "relative_emd", "ssim", "flip"}
        assert r["ssim"] is None and r["flip"] is None  # --image-size 0


@pytest.mark.parametrize("args, text", [
    (["--budget", "0.5"], "--budget"), (["--budget", "nan"], "--budget"), (["--splits", "0"], "--splits"),
    (["--image-size", "4"], "--image-size"), (["--seed", "-1"], "--seed"),
])
def test_fhm_compare_bad_arguments_are_one_line(args, text, capfd):
    code = main(["compare", str(TFX), *args])
    _, err = capfd.readouterr()
    assert code == 2 and err.count("\n") == 1 and err.startswith("error: ") and text in err, err


def test_fhm_compare_refuses_a_groom(tmp_path, capfd):
    path = fhm.io.save(fhm.generate.fig1("f"), tmp_path / "g.usda")
    assert main(["compare", str(path)]) == 2
    assert "not explicit hair" in capfd.readouterr().err


def test_on_a_synthetic_groom_exact_storage_scores_one_and_the_true_model_is_near_the_floor():
    """fhm's own hair, where the truth is known (a fractional groom expanded): the baseline scores the floor
    exactly, and the fractional model at a generous budget (5x: about the true bundle count) comes close."""
    hair = fhm.generate.expand(fhm.generate.paper(bundles=40, hairs=1600), space="object")
    doc = P.compare(hair, budgets=(5.0,), splits=1, image_size=0, representations=["fractional"])
    base = next(r for r in doc["rows"] if r["representation"] == "strands")
    assert base["mean_ratio"] == 1.0 and base["emd_ratio"] == 1.0 and base["p95_ratio"] == 1.0
    frac = next(r for r in doc["rows"] if r["representation"] == "fractional")
    assert not frac["over_budget"] and frac["bytes_ratio"] >= 5.0
    assert frac["mean_ratio"] < 1.3 and frac["emd_ratio"] < 1.3, frac
