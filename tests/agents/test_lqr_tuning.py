"""The LQR tuning protocol (agents.suite_tuning.tune_lqr) and its record (lqr.yml)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

import agents.suite_tuning as st
from agents.suite_episodes import make_vector_env
from agents.suite_tuning import LQR_FILE, lqr_controller, tune_lqr

SCANS = Path(__file__).parents[2] / "docs" / "lqr_scans"


def test_scan_scores_the_full_product_and_resumes_from_its_checkpoint(tmp_path, monkeypatch):
    calls = []
    real = st._score

    def counted(task, ctrl, seed, n):
        calls.append(seed)
        return real(task, ctrl, seed, n)

    monkeypatch.setattr(st, "_score", counted)
    ck = tmp_path / "scan.json"
    kw = dict(n_train=4, n_validation=4, r_grid=(1.0, 3.0, 10.0), qv_grid=(0.1, 10.0),
              finalists=2, checkpoint=ck)
    res = tune_lqr("Calm", "lqr_ff", **kw)
    pairs = {(r["R_scale"], r["Qv_scale"]) for r in res["scan"]}
    assert pairs == {(r, q) for r in (1.0, 3.0, 10.0) for q in (0.1, 10.0)}  # every pair
    assert calls.count(st.TRAIN_SEED) == 6 and calls.count(st.VALIDATION_SEED) == 2
    ranked = sorted(res["scan"], key=lambda r: (r["train_P"], r["train_cvar"]))[:2]
    assert all("val_P" in r for r in ranked)  # the two best on training seeds, validated
    sel = min(ranked, key=lambda r: (r["val_P"], r["val_cvar"]))
    assert (res["R_scale"], res["Qv_scale"]) == (sel["R_scale"], sel["Qv_scale"])
    assert res["interior"] is False  # the Qv grid (0.1, 10) has no interior point
    # resumed: nothing is scored again, the same result comes back
    calls.clear()
    assert tune_lqr("Calm", "lqr_ff", **kw) == res and calls == []
    assert [(r["R_scale"], r["Qv_scale"]) for r in res["finalists"]] == [
        (r["R_scale"], r["Qv_scale"]) for r in sorted(ranked, key=lambda r: (r["val_P"],
                                                                             r["val_cvar"]))]
    # interrupted after three candidates: only the other three (and validation) run again
    half = json.loads(ck.read_text())
    half["scan"] = [{k: r[k] for k in ("R_scale", "Qv_scale", "train_P", "train_cvar")}
                    for r in half["scan"][:3]]
    ck.write_text(json.dumps(half))
    calls.clear()
    again = tune_lqr("Calm", "lqr_ff", **kw)
    assert calls.count(st.TRAIN_SEED) == 3 and calls.count(st.VALIDATION_SEED) == 2
    assert again == res  # common random numbers: the same scores, the same selection
    # a checkpoint of another scan (kind, episode count) is refused, naming the file
    with pytest.raises(ValueError, match="scan.json"):
        tune_lqr("Calm", "lqr", **kw)
    with pytest.raises(ValueError, match="scan.json"):
        tune_lqr("Calm", "lqr_ff", **{**kw, "n_train": 5})
    (tmp_path / "bad.json").write_text("[1, 2]")
    with pytest.raises(ValueError, match="bad.json"):
        tune_lqr("Calm", "lqr_ff", **{**kw, "checkpoint": tmp_path / "bad.json"})
    with pytest.raises(ValueError, match="does not exist"):
        tune_lqr("Calm", "lqr_ff", **{**kw, "checkpoint": tmp_path / "no" / "scan.json"})
    with pytest.raises(ValueError, match="r_grid"):
        tune_lqr("Calm", "lqr", r_grid=(1.0, -2.0), qv_grid=(1.0,))


def test_the_record_is_the_protocol_applied_to_the_stored_scans():
    # lqr.yml's selection of every task and kind is what tune_lqr's rule picks from the
    # scan kept in docs/lqr_scans (three best on training seeds, the best on validation)
    table = yaml.safe_load(LQR_FILE.read_text())
    assert len(table) == 5
    for env_id, kinds in table.items():
        name = env_id.removeprefix("OffshoreCrane").removesuffix("-v1")
        for kind, sel in kinds.items():
            src = "lqr" if name == "Irregular" else kind  # no regular wave: ff gain is zero
            scan = json.loads((SCANS / f"{name}_{src}.json").read_text())
            assert scan["task"] == env_id and scan["kind"] == src
            assert scan["n_train"] == 128 and scan["n_validation"] == 256
            assert len(scan["scan"]) >= 108  # the whole 12 x 9 product at least
            assert {(r["R_scale"], r["Qv_scale"]) for r in scan["scan"]} >= {
                (r, q) for r in st.R_GRID for q in st.QV_GRID}
            top = sorted(scan["scan"], key=lambda r: (r["train_P"], r["train_cvar"]))[:3]
            best = min(top, key=lambda r: (r["val_P"], r["val_cvar"]))
            assert (sel["R_scale"], sel["Qv_scale"]) == (best["R_scale"], best["Qv_scale"])


def test_a_shipped_residual_keeps_the_base_it_was_trained_on():
    # residual_LimitedTagline_s* were trained on R x 3, Qv x 0.1; lqr.yml now selects
    # another LQR+ff: the loaded policy's base is the recorded one, not today's
    from agents.learners import load_policy

    task = "OffshoreCraneLimitedTagline-v1"
    rec = json.loads((st.POLICY_DIR / "residual_LimitedTagline_s0.json").read_text())
    gains = rec["residual"]["base"]
    assert (gains["R_scale"], gains["Qv_scale"]) == (3.0, 0.1)
    assert (gains["R_scale"], gains["Qv_scale"]) != tuple(st.tuned_lqr(task, "lqr_ff").values())
    pol = load_policy(st.POLICY_DIR / "residual_LimitedTagline_s0.zip", task)
    venv = make_vector_env(task, 1)
    try:
        want = lqr_controller(venv, "lqr_ff", 3.0, 0.1)
        tuned = lqr_controller(venv, "lqr_ff", **{
            k.replace("R_scale", "r_scale").replace("Qv_scale", "qv_scale"): v
            for k, v in st.tuned_lqr(task, "lqr_ff").items()})
    finally:
        venv.close()
    obs = np.random.default_rng(3).normal(size=(64, 6)) * [1, 0.3, 0.05, 0.03, 1, 1]
    np.testing.assert_array_equal(pol.base(obs), want(obs))
    assert np.max(np.abs(tuned(obs) - want(obs))) > 1e-3


@pytest.mark.parametrize("bad", [{"R_scale": -1.0, "Qv_scale": 1.0}, {"R_scale": 1.0},
                                 [3.0, 0.1]])
def test_residual_gains_are_checked(bad, tmp_path):
    from agents.learners.train import train_learner

    with pytest.raises((ValueError, TypeError), match="residual_gains"):
        train_learner("residual_ppo_lagrangian", "OffshoreCraneLimitedTagline-v1",
                      timesteps=64, out_dir=tmp_path, overrides={"residual_gains": bad},
                      progress=False)
    assert not list(tmp_path.iterdir())
