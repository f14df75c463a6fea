"""The embedded default's intrinsic paths are reproducible from the pre-fit model.

What is checked, and how (honestly):

- fast, exact: applying the recorded solution (``holzbaur2005_thumb.pathfit.json``: the six
  fitted numbers per muscle) to the pre-fit model gives the embedded model exactly, field by
  field, sources included; the recorded forces are the embedded model's forces;
- slow (``-m slow``, about half a minute): refitting from the pre-fit model gives the embedded
  model (the optimizer is deterministic: fixed Sobol starts; on this machine the result is
  identical to the last bit, the test allows 1e-9 m for other platforms' floating point).
"""

import numpy as np
import pytest

from thumbopt.model import load_spec
from thumbopt.model.default_model import build_default_spec, default_model_path
from thumbopt.model.literature import pearlman
from thumbopt.model.spec import INTRINSIC
from thumbopt.model.thumb import ThumbModel
from thumbopt.pathfit.fit import POSTURES, FitOptions, muscle_fit_at
from thumbopt.pathfit.fitted import fitted_spec, read_record, run_fit


@pytest.fixture(scope="module")
def record():
    rec = read_record(default_model_path())
    assert rec is not None, "the fit record is missing beside the embedded model"
    return rec


def _fits_from_record(spec, record):
    options = FitOptions(**record["options"])
    return {m: muscle_fit_at(spec, m, d["x_mm"], options=options) for m, d in record["muscles"].items()}


def test_recorded_solution_applied_to_the_prefit_model_gives_the_embedded_model(reference_dir, record):
    prefit = build_default_spec(reference_dir / "model" / "Stanford_VA_upper_limb_model_0.osim")
    assert fitted_spec(prefit, _fits_from_record(prefit, record)) == load_spec(None)


def test_refitting_the_embedded_model_from_its_record_is_idempotent(record):
    embedded = load_spec(None)
    assert fitted_spec(embedded, _fits_from_record(embedded, record)) == embedded


def test_record_forces_are_the_embedded_model_forces_and_the_targets_pearlmans(record):
    model = ThumbModel(load_spec(None))
    Q = np.stack([model.posture(p) for p in POSTURES])
    F = model.endpoint_forces(Q, map="3x3")
    assert sorted(record["muscles"]) == sorted(INTRINSIC)
    for m, d in record["muscles"].items():
        k = model.muscle_names.index(m)
        assert np.allclose(np.array(d["fitted_force_N"]), F[:, :, k] * d["fmax_N"], atol=1e-12)
        for i, p in enumerate(POSTURES):
            ref = pearlman(m, p)
            assert d["fmax_N"] == ref["FMAX_N"]
            assert np.array_equal(np.array(d["target_force_N"][i]), ref["force_N"])
        assert min(d["clearance_mm"]) >= 0.0
        assert d["spread"]["n_starts"] == record["options"]["n_starts"] == 16


@pytest.mark.slow
def test_refit_from_the_prefit_model_reproduces_the_embedded_model(reference_dir):
    prefit = build_default_spec(reference_dir / "model" / "Stanford_VA_upper_limb_model_0.osim")
    run = run_fit(prefit)
    embedded = load_spec(None)
    for m in INTRINSIC:
        a, b = run.spec.muscle(m), embedded.muscle(m)
        assert [p.body for p in a.points] == [p.body for p in b.points]
        assert np.allclose([p.location_m for p in a.points], [p.location_m for p in b.points], rtol=0, atol=1e-9)
