"""``thumbopt bench forcesets``: runs end to end on a few samples (speed is measured there, never
asserted here); its baselines agree with the sets they are measured beside."""

from __future__ import annotations

import json

import numpy as np
import pytest

from thumbopt.bench.forcesets import lp_loop, pycapacity_sets
from thumbopt.cli import main
from thumbopt.forcesets import feasible_sets, grid_directions, lonlat_grid
from thumbopt.model import load_model


def test_json_report(capsys):
    argv = [
        "bench",
        "forcesets",
        "--samples",
        "30",
        "--repeat",
        "1",
        "--pycapacity-subsample",
        "2",
        "--lp-subsample",
        "2",
        "--lp-step-deg",
        "30",
        "--json",
    ]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["samples"] == 30 and out["status"] == {"ok": 30} and out["chebyshev_certified"] == 30
    assert out["seconds"] > 0 and out["target_seconds"] == 5.0 and out["meets_target"] is None  # judged at 5000
    assert out["lp_loop"]["max_abs_support_difference_N"] <= 1e-6
    if isinstance(out["pycapacity"], dict):
        assert out["pycapacity"]["max_relative_volume_difference"] <= 1e-6
    else:
        assert "not installed" in out["pycapacity"]


def test_the_lp_loop_is_the_support_function():
    m = load_model()
    C = m.c_matrix(np.stack([m.posture("lateral"), m.posture("opposition")]))
    D = grid_directions(*lonlat_grid(45))
    _, sup = lp_loop(C, D, 0.05)
    assert np.abs(sup - feasible_sets(C, 0.05).support(D)).max() <= 1e-6


def test_pycapacity_builds_the_same_set_when_installed():
    pytest.importorskip(
        "pycapacity", reason="pycapacity is optional (pip install pycapacity); the bench compares with it"
    )
    m = load_model()
    C = m.c_matrix(m.posture("opposition")[None])
    for t in (0.05, np.inf):
        _, vols = pycapacity_sets(C, t, 1e-6)
        assert vols[0] == pytest.approx(feasible_sets(C, t).volume_N3[0], rel=1e-6)
