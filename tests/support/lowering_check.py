"""Every lowering in the test run checked against the reference (the lowering before plans).

An autouse fixture wraps :meth:`CompiledProblem.lowered`: each batch any test lowers is lowered
again by ``support/lowering_reference.py`` on its first samples, and every array must agree within
``REL`` of the array's scale (the planned path sums the same products in another order), or within
n u for a spec of n expression nodes where that is larger (u = 2^-53: the rounding bound of the
reference's own sums of up to n terms; e.g. an objective of 100 copies of ``force.x``, which the
reference adds one by one and the plan as the exact coefficient 100).
"""

from __future__ import annotations

import numpy as np
import pytest

from support import lowering_reference
from thumbopt.problems.compiled import CompiledProblem

#: relative to the largest magnitude of the reference array
REL = 1e-15
#: samples of each batch lowered again by the reference
SAMPLES = 8


def assert_same_lowering(new, old, rel: float = REL) -> None:
    """``new`` (a Lowered) equals ``old`` (the reference's) within ``rel`` of each array's scale."""
    assert new.sizes == old.sizes and new.sign == old.sign and new.n_activation == old.n_activation
    for name in ("q", "r", "G", "h", "A", "b", "lb", "ub", "P"):
        a, b = getattr(new, name), getattr(old, name)
        if b is None:
            assert a is None, name
            continue
        assert a.shape == b.shape, (name, a.shape, b.shape)
        # a sample with a NaN or inf in its data: both paths give it non-finite entries (but NaN
        # spreads over other entries in each: the plan multiplies a NaN of C by the zero weights
        # of other rows, the reference a NaN max force by the zeros of an identity)
        bad_a = ~np.isfinite(a).reshape(a.shape[0], -1).all(axis=1)
        bad_b = ~np.isfinite(b).reshape(b.shape[0], -1).all(axis=1)
        if name in ("lb", "ub"):
            np.testing.assert_array_equal(a, b, err_msg=name)
            continue
        np.testing.assert_array_equal(bad_a, bad_b, err_msg=f"{name}: samples with non-finite entries")
        finite = np.isfinite(a) & np.isfinite(b)
        scale = float(np.max(np.abs(b[finite]), initial=0.0))
        err = float(np.max(np.abs(a[finite] - b[finite]), initial=0.0))
        assert err <= rel * scale, f"{name}: |new - old| = {err:.3g} > {rel:g} x {scale:.3g}"
    assert len(new.epigraph) == len(old.epigraph)
    for e1, e2 in zip(new.epigraph, old.epigraph, strict=True):
        assert (e1.group, e1.mode, len(e1.pieces)) == (e2.group, e2.mode, len(e2.pieces))
        for p1, p2 in zip(e1.pieces, e2.pieces, strict=True):
            for g in set(p1.coef) | set(p2.coef):
                c1 = p1.coef.get(g, np.zeros_like(p2.coef.get(g, 0.0)))
                c2 = p2.coef.get(g, np.zeros_like(c1))
                np.testing.assert_allclose(c1, c2, rtol=0, atol=rel * max(float(np.max(np.abs(c2), initial=0)), 1e-300))
            np.testing.assert_allclose(
                p1.const, p2.const, rtol=0, atol=rel * max(float(np.max(np.abs(p2.const), initial=0)), 1e-300)
            )


def _head(lowered, k: int):
    """The first k samples of a Lowered (arrays only)."""
    from dataclasses import replace

    from thumbopt.problems.lowering import Aff, EpigraphVar

    cut = {
        name: getattr(lowered, name)[:k] if getattr(lowered, name) is not None else None
        for name in ("P", "q", "r", "G", "h", "A", "b", "lb", "ub")
    }
    epi = tuple(
        EpigraphVar(e.group, e.mode, tuple(Aff({g: c[:k] for g, c in p.coef.items()}, p.const[:k]) for p in e.pieces))
        for e in lowered.epigraph
    )
    return replace(lowered, epigraph=epi, **cut)


@pytest.fixture(autouse=True)
def _lowering_checked_against_reference(monkeypatch):
    planned = CompiledProblem.lowered

    def lowered(self, data):
        out = planned(self, data)
        k = min(data.N, SAMPLES)
        head = data.take(np.arange(k))
        trees = [self.spec.objective] + [node for _key, node in self.spec.constraints]
        nodes = sum(len(list(t.walk())) for t in trees)
        rel = max(REL, nodes * 2.0**-53)
        assert_same_lowering(_head(out, k), lowering_reference.lower(self.spec, self.shape, head), rel)
        return out

    monkeypatch.setattr(CompiledProblem, "lowered", lowered)
    yield
