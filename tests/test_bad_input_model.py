"""Bad input to the model layer and the CLI: one stderr line, exit status 2, nothing on stdout.

Each case is a command line and the files it needs (written into tmp_path: mutations of the
embedded default model and of the small hand-written .osim) -> a fragment the one-line message
must contain. Every case runs in-process through ``thumbopt.cli.main``.
"""

from __future__ import annotations

import copy
import errno
import math
import tomllib
from collections.abc import Callable

import pytest
import tomli_w

from support.cases import Case
from support.minimal_osim import JOINT, LINEAR, make_osim
from thumbopt.cli import main
from thumbopt.model.default_model import default_model_path

DEFAULT = tomllib.loads(default_model_path().read_text(encoding="utf-8"))
HOLZBAUR_COORDS = "cmc_flexion=20,cmc_abduction=-25,mp_flexion=-45,ip_flexion=-10"


def toml_model(edit: Callable[[dict], None]) -> Callable[[], str]:
    """The embedded default model with ``edit`` applied to its TOML mapping."""

    def make() -> str:
        d = copy.deepcopy(DEFAULT)
        edit(d)
        return tomli_w.dumps(d)

    return make


def muscle(d: dict, name: str) -> dict:
    return next(m for m in d["muscle"] if m["name"] == name)


def body(d: dict, name: str) -> dict:
    return next(b for b in d["body"] if b["name"] == name)


def setitem(path: str, value) -> Callable[[dict], None]:
    """``d[a][b]... = value`` for ``path = 'a.b.c'`` (integers index lists)."""

    def edit(d: dict) -> None:
        *head, last = path.split(".")
        for k in head:
            d = d[int(k)] if k.isdigit() else d[k]
        if value is _DELETE:
            del d[int(last) if last.isdigit() else last]
        else:
            d[int(last) if last.isdigit() else last] = value

    return edit


_DELETE = object()


def osim(**edits) -> Callable[[], str]:
    """The small .osim of tests/support with ``make_osim`` edits and text replacements
    (``replace=[(old, new), ...]``, each old text must occur)."""
    replace = edits.pop("replace", [])

    def make() -> str:
        text = make_osim(**edits)
        for old, new in replace:
            assert old in text, old
            text = text.replace(old, new, 1)
        return text

    return make


def osim_with_wrist() -> str:
    """The small .osim with a wrist ``flexion`` coordinate (range -1..1 rad) between radius and trapezium."""
    text = make_osim()
    start = text.index('<WeldJoint name="radius_trapezium">')
    end = text.index("</WeldJoint>", start) + len("</WeldJoint>")
    wrist = JOINT.format(
        name="wrist",
        parent="radius",
        child="trapezium",
        coord="flexion",
        offset="0 -0.05 0",
        axis="1 0 0",
        function=LINEAR,
    )
    return text[:start] + wrist + text[end:]


def coincident_points(d: dict) -> None:
    pts = muscle(d, "EPB")["point"]
    k = next(i for i in range(len(pts) - 1) if pts[i]["kind"] == "fixed" and pts[i + 1]["kind"] == "fixed")
    pts[k + 1] = dict(pts[k])


def tabled(table: str) -> Callable[[dict], None]:
    def edit(d: dict) -> None:
        m = muscle(d, "APB")
        m["point"] = []
        m["wrap"] = []
        m["moment_arm_table"] = table

    return edit


def rename(old: str, new: str) -> Callable[[dict], None]:
    return lambda d: muscle(d, old).__setitem__("name", new)


def model_case(id: str, make, fragment: str, name: str = "m.toml", cmd: str = "show") -> Case:
    return Case(f"{name.rsplit('.', 1)[-1]}-{id}", ("model", cmd, "--model", "{tmp}/" + name), fragment, {name: make})


def osim_case(id: str, make, fragment: str) -> Case:
    return model_case(id, make, fragment, name="m.osim")


def moment_arms(coords: str, *extra: str) -> tuple[str, ...]:
    return ("model", "moment-arms", "--coords", coords, *extra)


CASES = [
    # ------------------------------------------------------------------ CLI arguments
    Case("coords-nan", moment_arms("cmc_flexion=nan,cmc_abduction=0,mp_flexion=0,ip_flexion=0"), "not a finite angle"),
    Case("coords-inf", moment_arms("cmc_flexion=-inf,cmc_abduction=0,mp_flexion=0,ip_flexion=0"), "not a finite angle"),
    Case(
        "coords-1e400", moment_arms("cmc_flexion=1e400,cmc_abduction=0,mp_flexion=0,ip_flexion=0"), "not a finite angle"
    ),
    Case(
        "coords-beyond-a-turn",
        moment_arms("cmc_flexion=400,cmc_abduction=0,mp_flexion=0,ip_flexion=0"),
        "beyond a full turn",
    ),
    Case(
        "coords-twice",
        moment_arms("cmc_flexion=20,cmc_flexion=30,cmc_abduction=0,mp_flexion=0,ip_flexion=0"),
        "'cmc_flexion' is given twice",
    ),
    Case("coords-not-a-number", moment_arms("cmc_flexion=twenty"), "not a number: 'twenty'"),
    Case("coords-no-equals", moment_arms("cmc_flexion"), "expected NAME=DEGREES"),
    Case("coords-empty", moment_arms(""), "no angles given"),
    Case("coords-unknown", moment_arms("cmc_flexion=20,bogus=1"), "unknown coordinates ['bogus']"),
    Case("coords-missing", moment_arms("cmc_flexion=20"), "missing coordinates"),
    Case(
        "coords-out-of-range",
        moment_arms("cmc_flexion=60,cmc_abduction=0,mp_flexion=0,ip_flexion=0"),
        "outside the model's coordinate range: cmc_flexion=60",
    ),
    Case(
        "endpoint-forces-out-of-range",
        ("model", "endpoint-forces", "--coords", "cmc_flexion=0,cmc_abduction=-30,mp_flexion=0,ip_flexion=0"),
        "--allow-out-of-range",
    ),
    Case(
        "wrist-nan",
        ("model", "import", "{tmp}/w.osim", "-o", "{tmp}/w.toml", "--wrist", "flexion=nan"),
        "not a finite angle",
        {"w.osim": osim_with_wrist},
    ),
    Case(
        "wrist-twice",
        ("model", "import", "{tmp}/w.osim", "-o", "{tmp}/w.toml", "--wrist", "flexion=1,flexion=2"),
        "given twice",
        {"w.osim": osim_with_wrist},
    ),
    Case(
        "wrist-out-of-range",
        ("model", "import", "{tmp}/w.osim", "-o", "{tmp}/w.toml", "--wrist", "flexion=80"),
        "flexion=80 deg is outside the coordinate's range",
        {"w.osim": osim_with_wrist},
    ),
    Case(
        "wrist-unknown",
        ("model", "import", "{tmp}/w.osim", "-o", "{tmp}/w.toml", "--wrist", "bend=10"),
        "no coordinate 'bend'",
        {"w.osim": osim_with_wrist},
    ),
    Case(
        "wrist-thumb-coordinate",
        ("model", "import", "{tmp}/w.osim", "-o", "{tmp}/w.toml", "--wrist", "mp_flexion=10"),
        "is a thumb coordinate",
        {"w.osim": osim_with_wrist},
    ),
    Case("bench-lp-repeat-0", ("bench", "lp", "--repeat", "0"), "argument --repeat: 0 is below 1"),
    Case("bench-lp-n-negative", ("bench", "lp", "--n", "-5"), "argument --n: -5 is below 1"),
    Case("bench-lp-n-absurd", ("bench", "lp", "--n", "10000000000"), "above the limit of 1000000"),
    Case("bench-lp-n-float", ("bench", "lp", "--n", "1e5"), "not an integer: '1e5'"),
    Case("bench-lp-seed-nan", ("bench", "lp", "--seed", "nan"), "argument --seed: not an integer"),
    Case("bench-lp-cvxpy-n", ("bench", "lp", "--cvxpy-n", "0"), "argument --cvxpy-n"),
    Case("bench-lp-chunk-size", ("bench", "lp", "--chunk-size", "0"), "argument --chunk-size"),
    Case("bench-lp-highs-n", ("bench", "lp", "--highs-n", "-1"), "argument --highs-n"),
    Case("bench-model-n", ("bench", "model", "--n", "0"), "argument --n: 0 is below 1"),
    Case("bench-model-loop", ("bench", "model", "--loop-subsample", "x"), "argument --loop-subsample"),
    Case("bench-problems-samples", ("bench", "problems", "--samples", "0"), "argument --samples"),
    Case("bench-problems-rounds", ("bench", "problems", "--rounds", "-2"), "argument --rounds"),
    Case("bench-study-workers", ("bench", "study", "--workers", "0"), "argument --workers"),
    Case("bench-study-subsample", ("bench", "study", "--cvxpy-subsample", "1e3"), "argument --cvxpy-subsample"),
    Case(
        "study-samples-cap",
        ("study", "run", "s.toml", "-o", "{tmp}/r", "--samples", "99999999"),
        "above the limit of 1000000",
    ),
    Case("study-samples-small", ("study", "run", "s.toml", "-o", "{tmp}/r", "--samples", "5"), "below 10"),
    Case("study-workers", ("study", "run", "s.toml", "-o", "{tmp}/r", "--workers", "0"), "argument --workers"),
    Case("pathfit-starts", ("pathfit", "run", "--starts", "0"), "argument --starts"),
    Case("pathfit-seed", ("pathfit", "run", "--seed", "-1"), "argument --seed: -1 is below 0"),
    Case("report-cell", ("report", "{tmp}", "--cell", "first"), "not a cell number"),
    Case("report-timeout", ("report", "{tmp}", "--timeout", "0"), "argument --timeout: 0 is below 1"),
    Case("bench-report-repeat", ("bench", "report", "--repeat", "0"), "argument --repeat"),
    Case("unknown-option", ("model", "show", "--bogus"), "unrecognized arguments: --bogus"),
    Case("missing-subcommand", ("model",), "required: SUBCOMMAND"),
    Case("bad-choice", ("model", "endpoint-forces", "--posture", "fist"), "invalid choice: 'fist'"),
    Case("pearlman-no-muscles", ("model", "pearlman", "--muscles", ","), "no muscles given"),
    Case("pearlman-twice", ("model", "pearlman", "--muscles", "FPL,FPL"), "muscles given twice"),
    # ------------------------------------------------------------------ thumbopt TOML model files
    model_case(
        "joint-axis-nan",
        toml_model(setitem("body.0.joint.axis", [math.nan, 0.0, 1.0])),
        "[body[0].joint.axis]: axis is NaN",
    ),
    model_case("joint-axis-zero", toml_model(setitem("body.0.joint.axis", [0.0, 0.0, 0.0])), "has length 0"),
    model_case("joint-slope-zero", toml_model(setitem("body.0.joint.slope", 0.0)), "slope 0"),
    model_case(
        "point-nan",
        toml_model(lambda d: muscle(d, "FPL")["point"][3].__setitem__("location_m", [0.0, math.nan, 0.0])),
        "[muscle.FPL.point[3].location_m]: location is NaN",
    ),
    model_case(
        "point-huge",
        toml_model(lambda d: muscle(d, "FPL")["point"][2].__setitem__("location_m", [0.0, 12.0, 0.0])),
        "beyond 10 m",
    ),
    model_case("points-coincide", toml_model(coincident_points), "coincide"),
    model_case("wrap-radius-zero", toml_model(setitem("wrap.0.radius_m", 0.0)), "radius must be > 0"),
    model_case("wrap-radius-negative", toml_model(setitem("wrap.2.radius_m", -0.004)), "radius must be > 0"),
    model_case(
        "ellipsoid-axis-zero", toml_model(setitem("wrap.1.dimensions_m", [0.01, 0.0, 0.01])), "semi-axis must be > 0"
    ),
    model_case(
        "path-wrap-reversed",
        toml_model(lambda d: muscle(d, "FPL")["wrap"][0].update(start=6, end=1)),
        "reversed point range 6..1",
    ),
    model_case("range-reversed", toml_model(setitem("coordinate.0.range_deg", [45.0, -15.0])), "reversed"),
    model_case(
        "range-nan", toml_model(setitem("coordinate.0.range_deg", [math.nan, 45.0])), "range (deg) is NaN: [nan, 45]"
    ),
    model_case(
        "range-inf", toml_model(setitem("coordinate.1.range_deg", [-math.inf, 25.0])), "range (deg) is infinite"
    ),
    model_case("duplicate-muscle", toml_model(rename("EPB", "APL")), "duplicate muscle name 'APL'"),
    model_case(
        "duplicate-body",
        toml_model(lambda d: body(d, "firstmc").__setitem__("name", "firstmc1")),
        "duplicate body name 'firstmc1'",
    ),
    model_case(
        "duplicate-coordinate", toml_model(setitem("coordinate.1.name", "cmc_flexion")), "duplicate coordinate name"
    ),
    model_case("no-muscles", toml_model(setitem("muscle", [])), "the model has no muscles"),
    model_case(
        "no-thumb-muscle",
        toml_model(lambda d: d.__setitem__("muscle", [dict(muscle(d, "FPL"), name="XYZ")])),
        "is a thumb muscle",
    ),
    model_case(
        "force-inf",
        toml_model(lambda d: muscle(d, "FPL").__setitem__("max_isometric_force_N", math.inf)),
        "[muscle.FPL.max_isometric_force_N]: max_isometric_force_N is infinite",
    ),
    model_case(
        "force-nan",
        toml_model(lambda d: muscle(d, "FPL").__setitem__("max_isometric_force_N", math.nan)),
        "max_isometric_force_N is NaN",
    ),
    model_case(
        "force-absurd",
        toml_model(lambda d: muscle(d, "FPL").__setitem__("max_isometric_force_N", 1e9)),
        "0 < F <= 100000 N",
    ),
    model_case(
        "force-zero", toml_model(lambda d: muscle(d, "FPL").__setitem__("max_isometric_force_N", 0)), "out of range"
    ),
    model_case("unknown-table", toml_model(tabled("smutz1999")), "unknown moment_arm_table 'smutz1999'"),
    model_case(
        "table-without-muscle",
        toml_model(lambda d: (tabled("smutz1998")(d), rename("APB", "ABC")(d))),
        "table has no moment arms for 'ABC'",
    ),
    model_case(
        "force-string",
        toml_model(lambda d: muscle(d, "FPL").__setitem__("max_isometric_force_N", "201")),
        "expected a number, got a string",
    ),
    model_case(
        "force-bool",
        toml_model(lambda d: muscle(d, "FPL").__setitem__("max_isometric_force_N", True)),
        "expected a number, got a boolean",
    ),
    model_case(
        "range-string", toml_model(setitem("coordinate.0.range_deg", "-15..45")), "expected a list of 2 numbers"
    ),
    model_case(
        "range-list-of-lists",
        toml_model(setitem("coordinate.0.range_deg", [[1.0], [2.0]])),
        "expected a list of 2 numbers",
    ),
    model_case("sign-bool", toml_model(setitem("coordinate.0.anatomical_sign", True)), "expected an integer"),
    model_case("model-number", toml_model(setitem("model", 5)), "[model]: expected a table, got an integer"),
    model_case("muscles-number", toml_model(setitem("muscle", 5)), "[muscle]: expected a list"),
    model_case(
        "point-number",
        toml_model(lambda d: muscle(d, "FPL").__setitem__("point", [1, 2])),
        "[muscle.FPL.point[0]]: expected a table",
    ),
    model_case("joint-list", toml_model(setitem("body.0.joint", [1])), "expected a table, got a list"),
    model_case(
        "fixed-posture-string",
        toml_model(setitem("model.fixed_posture_deg.flexion", "none")),
        "[model.fixed_posture_deg.flexion]: expected a number",
    ),
    model_case("notes-number", toml_model(setitem("model.notes", [1])), "[model.notes[0]]: expected a string"),
    model_case(
        "misspelt-key", toml_model(lambda d: d["wrap"][0].__setitem__("radius_mm", 4.0)), "unknown key 'radius_mm'"
    ),
    model_case("missing-key", toml_model(setitem("coordinate.0.range_deg", _DELETE)), "missing key 'range_deg'"),
    model_case(
        "function-nan",
        toml_model(
            lambda d: next(p for m in d["muscle"] for p in m["point"] if p["kind"] == "moving")["term"][0]["function"][
                "y"
            ].__setitem__(0, math.nan)
        ),
        "function y is NaN",
    ),
    model_case(
        "function-type",
        toml_model(
            lambda d: next(p for m in d["muscle"] for p in m["point"] if p["kind"] == "moving")["term"][0][
                "function"
            ].__setitem__("type", "sine")
        ),
        "unknown function type 'sine'",
    ),
    model_case("tip-nan", toml_model(setitem("model.tip_location_m", [math.nan, 0.0, 0.0])), "tip location is NaN"),
    model_case("not-utf8", lambda: b'format = "thumbopt-model-1"\nname = "m\xfcller"\n', "not UTF-8"),
    model_case("binary", lambda: b"\x00\x01\x02", "binary"),
    model_case("bad-toml", lambda: "format = \n", "not valid TOML"),
    model_case("wrong-suffix", lambda: "x", "unknown model file type '.txt'", name="m.txt"),
    # ------------------------------------------------------------------ .osim files
    osim_case(
        "version-99999",
        osim(replace=[('Version="40000"', 'Version="99999"')]),
        "unsupported document Version 99999 (accepted: 10000-29999",
    ),
    osim_case(
        "version-3x", osim(replace=[('Version="40000"', 'Version="30000"')]), "unsupported document Version 30000"
    ),
    osim_case("version-missing", osim(replace=[(' Version="40000"', "")]), "no Version attribute"),
    osim_case("version-text", osim(replace=[('Version="40000"', 'Version="four"')]), "bad document Version 'four'"),
    osim_case(
        "encoding-unknown",
        osim(replace=[('encoding="UTF-8"', 'encoding="bogus-8"')]),
        "XML encoding declared as 'bogus-8'",
    ),
    osim_case(
        "encoding-multibyte",
        osim(replace=[('encoding="UTF-8"', 'encoding="shift_jis"')]),
        "XML encoding declared as 'shift_jis'",
    ),
    osim_case(
        "force-nan",
        osim(
            replace=[
                ("<max_isometric_force>100</max_isometric_force>", "<max_isometric_force>NaN</max_isometric_force>")
            ]
        ),
        "muscle 'FPL'/max_isometric_force]: the value is NaN",
    ),
    osim_case(
        "force-inf",
        osim(
            replace=[
                ("<max_isometric_force>100</max_isometric_force>", "<max_isometric_force>inf</max_isometric_force>")
            ]
        ),
        "the value is infinite",
    ),
    osim_case(
        "force-absurd",
        osim(
            replace=[
                ("<max_isometric_force>100</max_isometric_force>", "<max_isometric_force>1e9</max_isometric_force>")
            ]
        ),
        "0 < F <= 100000 N",
    ),
    osim_case(
        "force-negative",
        osim(
            replace=[
                ("<max_isometric_force>100</max_isometric_force>", "<max_isometric_force>-100</max_isometric_force>")
            ]
        ),
        "out of range",
    ),
    osim_case(
        "force-missing",
        osim(replace=[("<max_isometric_force>100</max_isometric_force>", "")]),
        "no max_isometric_force and no default",
    ),
    osim_case(
        "duplicate-muscle", osim(replace=[('Muscle name="APL"', 'Muscle name="FPL"')]), "duplicate muscle name 'FPL'"
    ),
    osim_case(
        "duplicate-body",
        osim(replace=[('<Body name="radius"/>', '<Body name="radius"/><Body name="radius"/>')]),
        "duplicate body name 'radius'",
    ),
    osim_case(
        "point-nan",
        osim(replace=[("<location>0.01 -0.02 0.0</location>", "<location>0.01 NaN 0.0</location>")]),
        "path point 2 <PathPoint>/location]: the value is NaN",
    ),
    osim_case(
        "point-text",
        osim(replace=[("<location>0.01 -0.02 0.0</location>", "<location>0.01 x 0.0</location>")]),
        "expected numbers",
    ),
    osim_case(
        "points-coincide",
        osim(
            fpl_last_point='<PathPoint name="p4"><socket_parent_frame>/bodyset/proximal_thumb'
            "</socket_parent_frame><location>0.008 -0.02 0.0</location></PathPoint>"
        ),
        "path points 3 and 4 are at the same place",
    ),
    osim_case("axis-zero", osim(replace=[("<axis>0 0 -1</axis>", "<axis>0 0 0</axis>")]), "has length 0"),
    osim_case("axis-nan", osim(replace=[("<axis>0 0 -1</axis>", "<axis>0 nan -1</axis>")]), "the value is NaN"),
    osim_case(
        "wrap-radius-zero", osim(replace=[("<radius>0.006</radius>", "<radius>0</radius>")]), "radius = 0 must be > 0"
    ),
    osim_case(
        "wrap-radius-negative", osim(replace=[("<radius>0.006</radius>", "<radius>-0.006</radius>")]), "must be > 0"
    ),
    osim_case("range-reversed", osim(replace=[("<range>-1 1</range>", "<range>1 -1</range>")]), "reversed"),
    osim_case("range-nan", osim(replace=[("<range>-1 1</range>", "<range>nan 1</range>")]), "the value is NaN"),
    osim_case(
        "no-muscles",
        osim(
            replace=[
                ('<Millard2012EquilibriumMuscle name="FPL">', "<!--"),
                ('<Millard2012EquilibriumMuscle name="APL">', "-->"),
                ("<max_isometric_force>50</max_isometric_force>\n    </Millard2012EquilibriumMuscle>", ""),
            ]
        ),
        "no muscles",
    ),
    osim_case("not-xml", lambda: b"\x89PNG\r\n\x1a\n", "not well-formed XML"),
    osim_case("missing-chain-body", osim(drop_joint="MCP"), "proximal_thumb"),
    # ------------------------------------------------------------------ model import
    Case(
        "import-over-input",
        ("model", "import", "{tmp}/m.osim", "-o", "{tmp}/m.osim"),
        "would replace the input file",
        {"m.osim": osim()},
    ),
    Case(
        "import-over-input-dot-path",
        ("model", "import", "{tmp}/m.osim", "-o", "{tmp}/./m.osim"),
        "would replace the input file",
        {"m.osim": osim()},
    ),
    Case(
        "import-missing-dir",
        ("model", "import", "{tmp}/m.osim", "-o", "{tmp}/nowhere/m.toml"),
        "its directory",
        {"m.osim": osim()},
    ),
    Case(
        "import-to-directory",
        ("model", "import", "{tmp}/m.osim", "-o", "{tmp}"),
        "it is a directory",
        {"m.osim": osim()},
    ),
    Case(
        "import-existing",
        ("model", "import", "{tmp}/m.osim", "-o", "{tmp}/old.toml"),
        "already exists; it is not replaced (give --force",
        {"m.osim": osim(), "old.toml": lambda: "keep me\n"},
    ),
    Case(
        "import-not-toml",
        ("model", "import", "{tmp}/m.osim", "-o", "{tmp}/m.json"),
        "must be a .toml file",
        {"m.osim": osim()},
    ),
    Case("import-missing-input", ("model", "import", "{tmp}/none.osim", "-o", "{tmp}/m.toml"), "file not found"),
    Case(
        "build-default-existing",
        ("model", "build-default", "{tmp}/m.osim", "-o", "{tmp}/old.toml"),
        "already exists",
        {"m.osim": osim(), "old.toml": lambda: "keep me\n"},
    ),
]


def _run(capsys, argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, case):
    for name, make in case.files.items():
        data = make()
        (tmp_path / name).write_bytes(data if isinstance(data, bytes) else data.encode("utf-8"))
    argv = [a.replace("{tmp}", str(tmp_path)) for a in case.argv]
    code, out, err = _run(capsys, argv)
    lines = err.strip().splitlines()
    assert code == 2, err
    assert out == ""
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("thumbopt: error: ")
    assert case.fragment in lines[0], lines[0]
    if case.files and "--model" in case.argv:  # the message names the file
        assert str(tmp_path) in lines[0]
    for name, make in case.files.items():  # inputs are never touched
        data = make()
        assert (tmp_path / name).read_bytes() == (data if isinstance(data, bytes) else data.encode("utf-8"))


def test_every_model_reader_rule_is_a_model_format_error(tmp_path):
    # the same files through the library: a ModelFormatError (an InputError), never anything else
    from thumbopt.errors import InputError
    from thumbopt.model import load_spec

    for case in CASES:
        if "--model" not in case.argv:
            continue
        ((name, make),) = case.files.items()
        data = make()
        path = tmp_path / f"{case.id}-{name}"
        path.write_bytes(data if isinstance(data, bytes) else data.encode("utf-8"))
        with pytest.raises(InputError) as info:
            load_spec(path)
        assert case.fragment in str(info.value)


# ---------------------------------------------------------------------- what the refusals leave usable
def test_out_of_range_is_accepted_when_asked_for(capsys):
    code, out, err = _run(
        capsys,
        moment_arms(
            "cmc_flexion=60,cmc_abduction=0,mp_flexion=0,ip_flexion=0", "--allow-out-of-range", "--format", "csv"
        ),
    )
    assert code == 0 and out.startswith("muscle,coordinate,moment_arm_mm")
    assert err.count("\n") == 1 and "note: outside the coordinate range: cmc_flexion=60" in err


def test_range_limits_are_inclusive(capsys):
    # the README's posture puts mp_flexion on its -45 deg limit (stored as -44.99999999997)
    code, out, err = _run(capsys, moment_arms(HOLZBAUR_COORDS, "--format", "csv"))
    assert code == 0 and err == ""


def test_wrist_out_of_range_imports_when_asked_for(tmp_path, capsys):
    (tmp_path / "w.osim").write_text(osim_with_wrist())
    code, out, err = _run(
        capsys,
        (
            "model",
            "import",
            str(tmp_path / "w.osim"),
            "-o",
            str(tmp_path / "w.toml"),
            "--wrist",
            "flexion=80",
            "--allow-out-of-range",
        ),
    )
    assert code == 0, err
    from thumbopt.model import read_spec

    assert read_spec(tmp_path / "w.toml").fixed_posture_rad["flexion"] == pytest.approx(math.radians(80))


def test_import_replaces_only_with_force_and_writes_a_loadable_file(tmp_path, capsys):
    from thumbopt.model import load_model

    (tmp_path / "m.osim").write_text(osim()())
    out_file = tmp_path / "m.toml"
    out_file.write_text("old\n")
    code, _, err = _run(capsys, ("model", "import", str(tmp_path / "m.osim"), "-o", str(out_file), "--force"))
    assert code == 0, err
    assert load_model(out_file).muscle_names == ("APL", "FPL")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.osim", "m.toml"]  # no temporary files left


def test_force_never_replaces_the_input_through_a_symlink(tmp_path, capsys):
    (tmp_path / "m.osim").write_text(osim()())
    (tmp_path / "link.toml").symlink_to(tmp_path / "m.osim")
    code, out, err = _run(
        capsys, ("model", "import", str(tmp_path / "m.osim"), "-o", str(tmp_path / "link.toml"), "--force")
    )
    assert code == 2 and out == "" and "would replace the input file" in err
    assert (tmp_path / "m.osim").read_text() == osim()()


def test_import_never_leaves_a_file_that_does_not_load(tmp_path, capsys, monkeypatch):
    from thumbopt.errors import ModelFormatError
    from thumbopt.model import spec as spec_module

    def broken(path):
        raise ModelFormatError("pretend the writer lost a key", file=str(path), key="muscle")

    monkeypatch.setattr(spec_module, "read_spec", broken)
    (tmp_path / "m.osim").write_text(osim()())
    code, out, err = _run(capsys, ("model", "import", str(tmp_path / "m.osim"), "-o", str(tmp_path / "m.toml")))
    assert code == 2 and out == "" and "does not load again" in err and "m.toml" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.osim"]


# ---------------------------------------------------------------------- the CLI's last resorts
@pytest.mark.parametrize(
    ("err_no", "words"),
    [
        (errno.ENOSPC, "no space left on the device"),
        (errno.EFBIG, "file too large for the file system"),
        (errno.EROFS, "a read-only file system"),
    ],
)
def test_os_error_while_writing_is_one_line_naming_the_path(tmp_path, capsys, monkeypatch, err_no, words):
    import os

    from thumbopt import files

    def fail(fd):
        raise OSError(err_no, os.strerror(err_no))

    monkeypatch.setattr(files.os, "fsync", fail)
    (tmp_path / "m.osim").write_text(osim()())
    target = tmp_path / "m.toml"
    code, out, err = _run(capsys, ("model", "import", str(tmp_path / "m.osim"), "-o", str(target)))
    assert code == 2 and out == "" and err.count("\n") == 1 and "Traceback" not in err
    assert err == f"thumbopt: error: {target}: {words}\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.osim"]


def test_an_internal_bug_is_one_line_and_exit_1(capsys, monkeypatch):
    from thumbopt.commands import model as model_commands

    def boom(args):
        raise ZeroDivisionError("a bug\nover two lines")

    monkeypatch.setattr(model_commands, "cmd_show", boom)
    code, out, err = _run(capsys, ("model", "show"))
    assert code == 1 and out == ""
    assert (
        err
        == "thumbopt: internal error: ZeroDivisionError: a bug over two lines (run with --debug for the traceback)\n"
    )
    with pytest.raises(ZeroDivisionError):
        main(["--debug", "model", "show"])


def test_debug_shows_the_traceback_of_bad_input(capsys):
    from thumbopt.errors import InputError

    with pytest.raises(InputError):
        main(["--debug", "bench", "lp", "--repeat", "0"])


def test_help_and_version_exit_0(capsys):
    assert main(["--version"]) == 0 and capsys.readouterr().out.startswith("thumbopt ")
    assert main(["model", "moment-arms", "--help"]) == 0
    assert "--allow-out-of-range" in capsys.readouterr().out
