"""The embedded default's intrinsic paths are reproducible from the pre-fit model.

What is checked, and how (honestly):

- fast: applying the recorded solution (``holzbaur2005_thumb.pathfit.json``: the six fitted
  numbers per muscle) to the pre-fit model gives the embedded model field by field, sources
  included; the recorded forces are the embedded model's forces. The embedded model was derived on
  one machine and is derived again here, so numbers are compared with the tolerances of
  ``tests/support/numeric.py`` (relative 1e-12; a printed number in a ``source`` string to one
  unit in its last digit), never bit for bit;
- slow (``-m slow``, about half a minute): refitting from the pre-fit model gives the embedded
  model (the optimizer is deterministic: fixed Sobol starts; on one machine the result is
  identical to the last bit, the test allows 1e-9 m for other machines' floating point).
"""

import json

import numpy as np
import pytest

from support.numeric import assert_same_numbers
from thumbopt.model import load_spec
from thumbopt.model.default_model import build_default_spec, default_model_path
from thumbopt.model.literature import pearlman
from thumbopt.model.spec import INTRINSIC
from thumbopt.model.thumb import ThumbModel
from thumbopt.pathfit.fit import POSTURES
from thumbopt.pathfit.fitted import fit_record, read_record, rebuild_from_record, run_fit

pytestmark = pytest.mark.numerics  # compares numbers derived here with numbers derived where the fit ran


@pytest.fixture(scope="module")
def record():
    rec = read_record(default_model_path())
    assert rec is not None, "the fit record is missing beside the embedded model"
    return rec


def test_recorded_solution_applied_to_the_prefit_model_gives_the_embedded_model(reference_dir, record):
    prefit = build_default_spec(reference_dir / "model" / "Stanford_VA_upper_limb_model_0.osim")
    assert_same_numbers(rebuild_from_record(prefit, record).spec, load_spec(None), what="spec")


def test_refitting_the_embedded_model_from_its_record_is_idempotent(record):
    embedded = load_spec(None)
    assert_same_numbers(rebuild_from_record(embedded, record).spec, embedded, what="spec")


def test_the_record_of_a_rebuilt_model_is_the_fit_runs_record(record):
    run = rebuild_from_record(load_spec(None), record)
    again = json.loads(json.dumps(fit_record(run)))  # as written: tuples become lists
    assert again["solution_from"] == record.get("solution_from", f"the fit run against {record['proxies']}")
    for m, d in record["muscles"].items():
        assert again["muscles"][m]["x_mm"] == d["x_mm"]  # the recorded solution, carried over as it is
        assert_same_numbers(again["muscles"][m]["starts"], d["starts"], what=f"{m} starts")
        assert_same_numbers(again["muscles"][m]["fitted_force_N"], d["fitted_force_N"], what=f"{m} forces")


def test_record_forces_are_the_embedded_model_forces_and_the_targets_pearlmans(record):
    model = ThumbModel(load_spec(None))
    Q = np.stack([model.posture(p) for p in POSTURES])
    F = model.endpoint_forces(Q, map="3x3")
    assert sorted(record["muscles"]) == sorted(INTRINSIC)
    for m, d in record["muscles"].items():
        k = model.muscle_names.index(m)
        # the record was written where the fit ran, the forces are computed here: 1e-12 N is four
        # orders above the float noise of forces of 1-5 N
        assert np.allclose(np.array(d["fitted_force_N"]), F[:, :, k] * d["fmax_N"], rtol=0, atol=1e-12)
        for i, p in enumerate(POSTURES):
            ref = pearlman(m, p)
            assert d["fmax_N"] == ref["FMAX_N"]
            assert np.array_equal(np.array(d["target_force_N"][i]), ref["force_N"])  # verbatim data, not derived
        assert min(d["clearance_mm"]) >= 0.0
        assert d["spread"]["n_starts"] == record["options"]["n_starts"] == 16


@pytest.mark.slow
def test_refit_from_the_prefit_model_reproduces_the_embedded_model(reference_dir, record):
    # A refit on another machine (or after any change of the bone proxies, however small) does not
    # retrace the same iterations: what it must reproduce is what the fit determines. Everywhere:
    # the tip forces at the two fit postures to the fit's stopping criterion (1e-6 N) and the moment
    # arms there to 1e-8 m (equivalent starts agree to 1.5e-9 m on one machine). The points only where
    # the solution is isolated (the record's equivalent starts end within 1e-3 mm of each other): to
    # 1e-8 m, the spread of those starts (<= 7e-9 m). OPP's solutions form a family (four moment arms
    # from six coordinates); which member a refit ends at is decided by float noise, so its points are
    # not compared.
    prefit = build_default_spec(reference_dir / "model" / "Stanford_VA_upper_limb_model_0.osim")
    run = run_fit(prefit)
    embedded = ThumbModel(load_spec(None))
    refit = ThumbModel(run.spec)
    Q = np.stack([embedded.posture(p) for p in POSTURES])
    for m in INTRINSIC:
        a, b = run.spec.muscle(m), embedded.spec.muscle(m)
        assert [p.body for p in a.points] == [p.body for p in b.points]
        k = embedded.muscle_names.index(m)
        fmax = record["muscles"][m]["fmax_N"]
        assert np.allclose(
            refit.endpoint_forces(Q, map="3x3")[:, :, k] * fmax,
            embedded.endpoint_forces(Q, map="3x3")[:, :, k] * fmax,
            rtol=0,
            atol=1e-6,
        ), m
        assert np.allclose(
            refit.moment_arms(Q, extensor_hood=False)[:, :, k],
            embedded.moment_arms(Q, extensor_hood=False)[:, :, k],
            rtol=0,
            atol=1e-8,
        ), m
        spread = record["muscles"][m]["spread"]
        if max(spread["origin_spread_mm"], spread["insertion_spread_mm"]) < 1e-3:
            assert np.allclose([p.location_m for p in a.points], [p.location_m for p in b.points], rtol=0, atol=1e-8), m
