"""The FMU interface is frozen: each built FMU's modelDescription.xml against a checked-in copy.

``torsionchain/fmu/models/<Model>.xml``, beside the models (and the same bytes under
``tests/data/model_descriptions/``), are the descriptions of the pythonfmu FMUs as
built before the package was split into one-way layers, with the attributes that change on every build or code change
replaced by placeholders: ``guid``, ``generationDateAndTime`` and the runtime hash inside
``generationTool``.  Everything else -- variable names, value references, causality,
variability, units, start values, min/max, display units, descriptions, UnitDefinitions,
LogCategories, ModelStructure, DefaultExperiment, the capability flags -- must agree element
by element and attribute by attribute.  To change the interface on purpose, rebuild and copy
the new description here (with the placeholders), and say so in the change.
"""
from __future__ import annotations

import re
import subprocess
import sys
import zipfile
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

DATA = Path(__file__).parent / "data" / "model_descriptions"
#: the checked-in descriptions beside the models, in the package
PACKAGE = Path(__import__("torsionchain.fmu", fromlist=["fmu"]).__file__).parent / "models"
MODELS = ("GearTrainTorque", "GearTrainFixedEnd", "DCServoMotor", "InductionMotor", "ServoDrive")
#: the models of the session's build (``fmu_dir``); the others are built here, by the same builder
SESSION_BUILT = ("GearTrainTorque", "GearTrainFixedEnd", "DCServoMotor", "InductionMotor")
#: attributes of fmiModelDescription that differ from build to build (not part of the interface)
VOLATILE = ("guid", "generationDateAndTime")
_RUNTIME = re.compile(r"\(runtime [0-9a-z]+\)")


def _normalized_root_attrib(el: ET.Element) -> dict:
    attrib = {k: v for k, v in el.attrib.items() if k not in VOLATILE}
    if "generationTool" in attrib:
        attrib["generationTool"] = _RUNTIME.sub("(runtime *)", attrib["generationTool"])
    return attrib


def assert_same_element(got: ET.Element, want: ET.Element, path: str = ""):
    """Element by element: the same tag, attributes and children in the same order (no text)."""
    here = f"{path}/{want.tag}"
    if want.get("name") is not None:
        here += f"[@name={want.get('name')!r}]"
    elif want.get("index") is not None:
        here += f"[@index={want.get('index')}]"
    assert got.tag == want.tag, here
    if want.tag == "fmiModelDescription":
        g, w = _normalized_root_attrib(got), _normalized_root_attrib(want)
        assert set(VOLATILE) <= set(got.attrib), f"{here}: {set(VOLATILE) - set(got.attrib)} missing"
    else:
        g, w = dict(got.attrib), dict(want.attrib)
    for k in sorted(set(g) | set(w)):
        assert g.get(k) == w.get(k), f"{here}@{k}: {g.get(k)!r} != {w.get(k)!r} (checked in)"
    assert [c.tag for c in got] == [c.tag for c in want], f"{here}: children differ"
    for gc, wc in zip(got, want):
        assert_same_element(gc, wc, here)


@pytest.fixture(scope="module")
def built(fmu_dir, tmp_path_factory) -> dict:
    """``{model: FMU path}``: the session's FMUs and those of :data:`MODELS` it lacks, built here
    (``torsionchain.fmu.build.build``, in a fresh process as the session's build)."""
    paths = {m: fmu_dir / f"{m}.fmu" for m in SESSION_BUILT}
    rest = [m for m in MODELS if m not in SESSION_BUILT]
    out = tmp_path_factory.mktemp("more_fmus")
    proc = subprocess.run([sys.executable, "-m", "torsionchain.fmu.build", "--models", *rest, "--out", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"fmu build:\n{proc.stdout}{proc.stderr}"
    return dict(paths, **{m: out / f"{m}.fmu" for m in rest})


def _built(built: dict, model: str) -> ET.Element:
    with zipfile.ZipFile(built[model]) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


@pytest.mark.parametrize("model", MODELS)
def test_built_fmu_has_the_checked_in_interface(built, model):
    assert_same_element(_built(built, model), ET.parse(PACKAGE / f"{model}.xml").getroot())


@pytest.mark.parametrize("model", MODELS)
def test_generated_description_is_the_checked_in_one(model):
    """Without a build: the text the builder writes (:func:`model_description_xml`) has the interface
    checked in beside the models."""
    from torsionchain.fmu.description import model_description_xml

    got = ET.fromstring(model_description_xml(model).encode())
    assert_same_element(got, ET.parse(PACKAGE / f"{model}.xml").getroot())


def test_the_package_and_test_copies_are_the_same():
    """The descriptions beside the models and those under tests/data are one interface."""
    assert sorted(p.name for p in PACKAGE.glob("*.xml")) == sorted(f"{m}.xml" for m in MODELS)
    for m in MODELS:
        assert (PACKAGE / f"{m}.xml").read_bytes() == (DATA / f"{m}.xml").read_bytes(), m


@pytest.mark.parametrize("model", MODELS)
def test_model_description_xml_is_the_built_text(built, model):
    """``model_description_xml`` (what the native FMUs copy) is the text in the built FMU, up to the
    generation time (and, outside an FMU, the runtime hash in ``guid`` and ``generationTool``)."""
    from torsionchain.fmu.description import model_description_xml

    with zipfile.ZipFile(built[model]) as z:
        built = z.read("modelDescription.xml").decode("utf-8")
    digest = re.search(r"\(runtime ([0-9a-f]+)\)", built).group(1)
    text = model_description_xml(model, runtime_id=digest)
    time = re.compile(r' generationDateAndTime="[^"]*"')
    assert time.sub("", text) == time.sub("", built)


def test_the_comparison_catches_a_changed_interface():
    """The checker itself: a changed value reference, unit or start value is reported."""
    want = ET.parse(DATA / "GearTrainTorque.xml").getroot()
    for attr, value in (("valueReference", "99"), ("unit", "deg"), ("start", "1.0")):
        got = ET.parse(DATA / "GearTrainTorque.xml").getroot()
        var = got.find("ModelVariables/ScalarVariable[@name='M0']")
        (var if attr == "valueReference" else var[0]).set(attr, value)
        with pytest.raises(AssertionError, match=attr):
            assert_same_element(got, want)
    got = ET.parse(DATA / "GearTrainTorque.xml").getroot()
    got.set("guid", "{other}")
    got.set("generationTool", _RUNTIME.sub("(runtime 123456789abc)", got.get("generationTool")))
    assert_same_element(got, want)          # volatile attributes are ignored
