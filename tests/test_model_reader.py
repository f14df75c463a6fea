"""Reading OpenSim files: structure, semantics, and the errors bad input gets."""

import numpy as np
import pytest

from support.minimal_osim import LINEAR, make_osim
from support.numeric import assert_same_numbers
from thumbopt.errors import ModelFormatError, UnsupportedElementError
from thumbopt.model import load_model, load_osim, load_spec, read_spec, write_spec
from thumbopt.model.spec import INTRINSIC
from thumbopt.model.thumb import ThumbModel


def write(tmp_path, text, name="m.osim"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_minimal_model_reads_and_computes(tmp_path):
    spec = load_osim(write(tmp_path, make_osim()))
    assert spec.coordinate_names == ("cmc_flexion", "cmc_abduction", "mp_flexion", "ip_flexion")
    assert [m.name for m in spec.muscles] == ["APL", "FPL"]
    model = ThumbModel(spec)
    # inferred signs make FPL a flexor and APL an abductor, as in Smutz 1998
    r = model.geometric_moment_arms(np.zeros((1, 4)))[0]
    sign = model.anatomical_sign
    fpl, apl = model.muscle_names.index("FPL"), model.muscle_names.index("APL")
    assert (sign[[0, 2, 3]] * r[[0, 2, 3], fpl] > 0).all()
    assert sign[1] * r[1, apl] > 0
    C = model.c_matrix(np.full((1, 4), 0.4))  # (a straight chain is singular: bend it)
    assert C.shape == (1, 4, 2) and np.isfinite(C).all()


def test_toml_round_trip_keeps_everything(tmp_path, reference_dir):
    spec = load_osim(reference_dir / "model" / "Stanford_VA_upper_limb_model_0.osim")
    write_spec(spec, tmp_path / "h.toml")
    again = read_spec(tmp_path / "h.toml")
    # Exact on purpose: written and read back on the same machine, no arithmetic in between (TOML
    # floats round-trip exactly), and the same code on equal specs computes the same bits.
    assert again == spec
    q = np.radians([[20.0, -25.0, -45.0, -10.0]])
    assert np.array_equal(ThumbModel(again).moment_arms(q), ThumbModel(spec).moment_arms(q))


@pytest.mark.numerics
def test_embedded_default_is_reproducible_from_the_osim(reference_dir):
    # The embedded default is build_default_spec (this test) followed by `thumbopt pathfit run`, which
    # replaces the five intrinsic muscles' table moment arms by fitted paths, adds the body they use
    # (thirdmc) and a note. Everything else must equal the build; the fitted part is checked in
    # tests/test_pathfit_default.py (from the fit record; and by a slow refit). The embedded file was
    # built on another machine: derived numbers (rotations from Euler angles, degrees from radians)
    # differ in their last bits between CPUs, so they are compared with tests/support/numeric.py's
    # tolerances (relative 1e-12), never bit for bit.
    from dataclasses import replace

    from thumbopt.model.default_model import build_default_spec

    built = build_default_spec(reference_dir / "model" / "Stanford_VA_upper_limb_model_0.osim")
    embedded = load_spec(None)
    names = {b.name for b in built.bodies}
    assert [b.name for b in embedded.bodies if b.name not in names] == ["thirdmc"]
    assert embedded.notes[: len(built.notes)] == built.notes and len(embedded.notes) == len(built.notes) + 1
    assert [m.name for m in embedded.muscles] == [m.name for m in built.muscles]
    for mb, me in zip(built.muscles, embedded.muscles, strict=True):
        if mb.name in INTRINSIC:
            assert not mb.has_path and me.has_path and me.moment_arm_table is None
            assert me.max_isometric_force_N == mb.max_isometric_force_N
        else:
            assert_same_numbers(me, mb, what=mb.name)

    def strip(s):
        return replace(
            s,
            muscles=tuple(m for m in s.muscles if m.name not in INTRINSIC),
            bodies=tuple(b for b in s.bodies if b.name in names),
            notes=s.notes[: len(built.notes)],
        )

    assert_same_numbers(strip(embedded), strip(built), what="spec")


def test_default_model_needs_no_reference_files():
    model = load_model()
    assert model.muscle_names == ("APL", "EPB", "EPL", "FPL", "APB", "ADPt", "ADPo", "FPB", "OPP")
    assert all(m.source for m in model.spec.muscles)


@pytest.mark.parametrize(
    "edit, error, words",
    [
        ({"drop_joint": "MCP"}, ModelFormatError, "proximal_thumb"),
        ({"distal_body": ""}, ModelFormatError, "distal_thumb"),
        (
            {
                "wrap": '<WrapTorus name="MPcyl"><active>true</active><inner_radius>0.004</inner_radius>'
                "<outer_radius>0.008</outer_radius></WrapTorus>"
            },
            UnsupportedElementError,
            "WrapTorus",
        ),
        ({"wrap_ref": "nowhere"}, ModelFormatError, "nowhere"),
        ({"function": '<Sine name="function"><amplitude>1</amplitude></Sine>'}, UnsupportedElementError, "Sine"),
        (
            {
                "fpl_last_point": '<PathPoint name="p4"><socket_parent_frame>/bodyset/ghost</socket_parent_frame>'
                "<location>0 0 0</location></PathPoint>"
            },
            ModelFormatError,
            "ghost",
        ),
    ],
)
def test_bad_models_raise_typed_errors_naming_file_and_element(tmp_path, edit, error, words):
    path = write(tmp_path, make_osim(**edit))
    with pytest.raises(error) as exc:
        load_osim(path)
    assert str(path) in str(exc.value) and words in str(exc.value)


def test_inactive_torus_is_ignored(tmp_path):
    torus = (
        '<WrapTorus name="MPcyl"><active>false</active><inner_radius>0.004</inner_radius>'
        "<outer_radius>0.008</outer_radius></WrapTorus>"
    )
    spec = load_osim(write(tmp_path, make_osim(wrap=torus)))
    assert spec.muscle("FPL").wraps == ()


def test_malformed_files(tmp_path):
    with pytest.raises(ModelFormatError, match="not well-formed"):
        load_osim(write(tmp_path, "<OpenSimDocument><Model>"))
    with pytest.raises(ModelFormatError, match="file not found"):
        load_osim(tmp_path / "absent.osim")
    with pytest.raises(ModelFormatError, match="OpenSimDocument"):
        load_osim(write(tmp_path, "<Other/>"))


def test_bad_toml_names_file_and_key(tmp_path):
    spec = load_spec(None)
    write_spec(spec, tmp_path / "m.toml")
    text = (tmp_path / "m.toml").read_text().replace('quadrant = "-x"', 'quadrant = "sideways"', 1)
    (tmp_path / "bad.toml").write_text(text)
    with pytest.raises(ModelFormatError) as exc:
        read_spec(tmp_path / "bad.toml")
    assert "bad.toml" in str(exc.value) and "quadrant" in str(exc.value) and "+x" in str(exc.value)


def test_missing_transform_function_semantics(tmp_path):
    no_fn = make_osim(function="")
    # OpenSim 4 documents: a coordinate without a function does not move the joint -> not a revolute joint
    with pytest.raises(UnsupportedElementError):
        load_osim(write(tmp_path, no_fn))
    spec = load_osim(write(tmp_path, no_fn, "m2.osim"), missing_transform_function="identity")
    assert len(spec.coordinates) == 4
    assert LINEAR  # the template's explicit function is what 4.x files carry


def test_wrist_posture_is_configurable(reference_dir):
    path = reference_dir / "model" / "Stanford_VA_upper_limb_model_0.osim"
    neutral = ThumbModel(load_osim(path))
    flexed = ThumbModel(load_osim(path, fixed_coordinates_rad={"flexion": 0.6}))
    q = neutral.posture("lateral")[None]
    k = neutral.muscle_names.index("EPL")
    assert neutral.spec.fixed_posture_rad["flexion"] == 0.0
    # the thumb's own moment arms barely change, the origin points do: EPL length differs
    assert abs(neutral.path_lengths(q)["EPL"][0] - flexed.path_lengths(q)["EPL"][0]) > 1e-3
    assert np.isfinite(flexed.moment_arms(q)[0, :, k]).all()
    with pytest.raises(ModelFormatError, match="no coordinate"):
        load_osim(path, fixed_coordinates_rad={"wrist_bend": 0.1})
