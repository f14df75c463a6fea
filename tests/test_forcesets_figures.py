"""The 3-D feasible-force-set figure draws polygons of different vertex counts whatever memory
holds (matplotlib 3.11 pads such polygons in an uninitialised array and takes the axes' limits
from all of it: matplotlib issue #32272)."""

from __future__ import annotations

import numpy as np
import pytest
from mpl_toolkits.mplot3d import art3d

from thumbopt.report import forcesets_figures as ff
from thumbopt.report import style as st

#: a square pyramid: one 4-vertex base and four triangles (N)
PYRAMID_N = np.array([[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0], [5, 5, 20]], dtype=float)
FACES = [[0, 1, 2, 3], [0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]]


class _DirtyNumpy:
    """numpy, except that its new float arrays hold what freed memory may: the float64 maximum."""

    def __getattr__(self, name):
        return getattr(np, name)

    @staticmethod
    def empty(shape, dtype=float, **kwargs):
        a = np.empty(shape, dtype=dtype, **kwargs)
        if a.dtype.kind == "f":
            a.fill(np.finfo(a.dtype).max)
        return a


def test_padded_faces_repeat_each_polygons_last_vertex_and_mask_it():
    faces = ff.padded_faces(PYRAMID_N, FACES + [[0, 1]])  # (a 2-vertex polygon is no face)
    assert faces.shape == (5, 4, 3)
    np.testing.assert_array_equal(faces.data[0], PYRAMID_N[[0, 1, 2, 3]])
    np.testing.assert_array_equal(faces.data[1], PYRAMID_N[[0, 1, 4, 4]])
    assert faces.mask[:, :, 0].tolist() == [[False] * 4] + [[False, False, False, True]] * 4
    assert (faces.mask.all(axis=-1) == faces.mask.any(axis=-1)).all()  # (a vertex is masked whole)
    assert ff.padded_faces(PYRAMID_N, [[0, 1]]) is None


def test_a_set_with_faces_of_different_vertex_counts_is_drawn_whatever_memory_holds(monkeypatch):
    monkeypatch.setattr(art3d, "np", _DirtyNumpy())
    arrow = ff.Arrow("palmar", np.array([12.0, 0.0, 0.0]), "k")
    fig = ff.polytope_figure([ff.SetPanel("pyramid", PYRAMID_N, FACES, [arrow])])
    ax = fig.axes[0]
    for lo, hi in (ax.get_xlim3d(), ax.get_ylim3d(), ax.get_zlim3d()):
        assert np.isfinite([lo, hi]).all() and -25.0 < lo < hi < 45.0  # (around the set and the arrow)
    png, _, _ = st.render(fig, svg=False)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_unpadded_faces_fail_so_with_this_matplotlib(monkeypatch):
    """The reason for padded_faces: given the polygons as a list, this matplotlib takes its limits
    from uninitialised padding (if a later matplotlib pads with NaN, this test says so)."""
    monkeypatch.setattr(art3d, "np", _DirtyNumpy())
    fig = st.new_figure(4, 4)
    ax = fig.add_subplot(projection="3d")
    collection = art3d.Poly3DCollection([PYRAMID_N[f] for f in FACES])
    if not np.isfinite(collection._faces).all() or np.abs(collection._faces).max() < 1e300:
        pytest.skip("this matplotlib does not keep uninitialised padding")
    with pytest.raises(ValueError, match="NaN or Inf"), np.errstate(over="ignore", invalid="ignore"):
        ax.add_collection3d(collection)
