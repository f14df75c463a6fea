"""Generated garbage for each model reader and for ``--coords``: it either loads into a model that
passes :func:`thumbopt.model.checks.check_spec`, or it is an InputError; never anything else.

The examples are bounded (tens per test) so the suite stays fast; each test also runs the valid
input once, so a reader that refused everything would fail.
"""

from __future__ import annotations

import copy
import tomllib
import xml.etree.ElementTree as ET

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from support.garbage import VALUES, dump, mutate, mutations_of
from support.minimal_osim import make_osim
from thumbopt.cli import main
from thumbopt.errors import InputError
from thumbopt.model import load_osim, read_spec
from thumbopt.model.checks import check_spec
from thumbopt.model.default_model import default_model_path

SETTINGS = settings(
    max_examples=40,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
DEFAULT = tomllib.loads(default_model_path().read_text(encoding="utf-8"))
MINIMAL_OSIM = make_osim()


def loads_or_input_error(load, path) -> bool:
    """True if ``path`` loaded (and then the model passes the checks), False on an InputError."""
    try:
        spec = load(path)
    except InputError as exc:
        assert "\n" not in str(exc)
        return False
    assert check_spec(spec) is spec
    return True


# ---------------------------------------------------------------------- values and documents
MUTATIONS = mutations_of(DEFAULT)


# ---------------------------------------------------------------------- thumbopt TOML model reader
READERS = pytest.mark.parametrize(
    ("load", "name"), [(read_spec, "m.toml"), (load_osim, "m.osim")], ids=["toml", "osim"]
)


@READERS
def test_valid_models_load(tmp_path, load, name):
    path = tmp_path / name
    path.write_text(tomli_w.dumps(DEFAULT) if name.endswith(".toml") else MINIMAL_OSIM)
    assert loads_or_input_error(load, path)


@READERS
@SETTINGS
@given(data=st.binary(max_size=600))
def test_readers_random_bytes(tmp_path, load, name, data):
    path = tmp_path / name
    path.write_bytes(data)
    loads_or_input_error(load, path)


@SETTINGS
@given(
    doc=st.dictionaries(
        st.sampled_from(["format", "model", "coordinate", "body", "wrap", "muscle", "x"]), VALUES, max_size=6
    ),
    tagged=st.booleans(),
)
def test_toml_reader_random_documents(tmp_path, doc, tagged):
    if tagged:
        doc["format"] = "thumbopt-model-1"
    path = tmp_path / "m.toml"
    path.write_text(dump(doc))
    assert not loads_or_input_error(read_spec, path)


@settings(SETTINGS, max_examples=80)
@given(mutations=MUTATIONS)
def test_toml_reader_mutations_of_the_default_model(tmp_path, mutations):
    path = tmp_path / "m.toml"
    path.write_text(dump(mutate(DEFAULT, mutations)))
    loads_or_input_error(read_spec, path)


# ---------------------------------------------------------------------- .osim reader
GARBAGE_NUMBERS = ["nan", "NaN", "inf", "-inf", "1e400", "0", "-1", "1e300", "-1e300", "abc", "", "1 2", "-0", "1e-320"]


def _osim_mutation(text: str, data) -> bytes:
    root = ET.fromstring(text.encode())
    elements = list(root.iter())
    for _ in range(data.draw(st.integers(1, 3))):
        el = data.draw(st.sampled_from(elements))
        action = data.draw(st.sampled_from(["text", "delete", "duplicate", "rename", "attribute"]))
        if action == "text":
            el.text = data.draw(st.sampled_from(GARBAGE_NUMBERS) | st.text(max_size=8))
        elif action in ("delete", "duplicate"):
            parent = next((p for p in elements if el in list(p)), None)
            if parent is None:
                continue
            if action == "delete":
                parent.remove(el)
            else:
                parent.append(copy.deepcopy(el))
        elif action == "rename":
            el.tag = data.draw(st.sampled_from(["PathPoint", "WrapSphere", "Body", "Constant", "Coordinate", "X"]))
        else:
            el.set(
                data.draw(st.sampled_from(["name", "Version"])), data.draw(st.sampled_from(GARBAGE_NUMBERS + ["FPL"]))
            )
        elements = list(root.iter())
    return ET.tostring(root, encoding="utf-8", xml_declaration=True)


@settings(SETTINGS, max_examples=80)
@given(data=st.data())
def test_osim_reader_mutations_of_a_small_model(tmp_path, data):
    path = tmp_path / "m.osim"
    path.write_bytes(_osim_mutation(MINIMAL_OSIM, data))
    loads_or_input_error(load_osim, path)


@settings(SETTINGS, max_examples=60)
@given(k=st.integers(0, 10_000), garbage=st.sampled_from(GARBAGE_NUMBERS))
def test_osim_reader_garbage_numbers(tmp_path, k, garbage):
    import re

    numbers = list(re.finditer(r"-?\d+(\.\d+)?", MINIMAL_OSIM))
    m = numbers[k % len(numbers)]
    path = tmp_path / "m.osim"
    path.write_text(MINIMAL_OSIM[: m.start()] + garbage + MINIMAL_OSIM[m.end() :])
    loads_or_input_error(load_osim, path)


# ---------------------------------------------------------------------- --coords
NAMES = ["cmc_flexion", "cmc_abduction", "mp_flexion", "ip_flexion", "bogus", ""]
NUMBER_TEXT = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-400, 400).map(str),
    st.sampled_from(["nan", "inf", "1e400", "-45", "x", "", " 10 ", "1,5"]),
)
COORDS = st.one_of(
    st.text(max_size=40),
    st.lists(st.tuples(st.sampled_from(NAMES), NUMBER_TEXT), max_size=6).map(
        lambda items: ",".join(f"{n}={v}" for n, v in items)
    ),
)


@settings(SETTINGS, max_examples=60)
@given(text=COORDS)
def test_coords_either_computes_or_is_one_line_exit_2(capsys, text):
    code = main(["model", "moment-arms", "--coords", text, "--format", "csv"])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    if code == 0:
        assert out.startswith("muscle,coordinate,moment_arm_mm") and "nan" not in out.lower()
    else:
        assert code == 2 and out == "" and len(err.strip().splitlines()) == 1


def test_valid_coords_compute(capsys):
    assert main(["model", "moment-arms", "--coords", "cmc_flexion=0,cmc_abduction=0,mp_flexion=0,ip_flexion=0"]) == 0
