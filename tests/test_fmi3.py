"""The FMI 3.0 native FMUs (torsionchain.native.fmi3): validation, description parity with the FMI 2.0
native FMUs, Co-Simulation and Model Exchange results against them.

The FMI 2.0 and 3.0 FMUs run the same C model and core (only the API file differs), so their
Co-Simulation results agree to rounding (<= 1e-14 of each signal's peak: the same operations on
the same data in two processes); Model Exchange through fmpy's CVode at the same tolerance calls
the same right-hand side in the same sequence, so it agrees to the solver's tolerance (rtol).
Every FMU runs in its own process (run_isolated); the descriptions are read by fmpy's parser.
"""
from __future__ import annotations

import io
import shutil
import zipfile
from pathlib import Path
from xml.etree.ElementTree import fromstring

import numpy as np
import pytest

from torsionchain.hosts.cross import LINUX64
from torsionchain.hosts.isolated import run_isolated

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
REF = "extra/org.fmi-standard.fmi-ls-ref"
#: the chain with links and a motor by default, all four models with -m slow
MODELS = ("GearTrainTorque", "DCServoMotor",
          pytest.param("GearTrainFixedEnd", marks=pytest.mark.slow), pytest.param("InductionMotor", marks=pytest.mark.slow))
CS_RTOL = 1e-14          # the same C code and compiler flags: rounding only
ME_RTOL = 1e-8           # CVode's relative tolerance of both runs


class _Builds:
    """The FMI 2.0 and FMI 3.0 native FMUs of a model (x86_64-linux), each built once per module."""

    def __init__(self, root: Path):
        self.root, self.done = root, set()

    def __call__(self, model: str) -> tuple:
        from torsionchain.native.build import build_one
        from torsionchain.native.fmi3 import build_fmi3

        d2, d3 = self.root / "fmi2", self.root / "fmi3"
        if model not in self.done:
            build_one(model, d2, validate=False, platforms=(LINUX64,))
            build_fmi3(d3, models=[model], platforms=(LINUX64,))
            self.done.add(model)
        return d2 / f"{model}.fmu", d3 / f"{model}.fmu"


@pytest.fixture(scope="module")
def builds(tmp_path_factory):
    return _Builds(tmp_path_factory.mktemp("fmi3"))


def _outputs(r: dict) -> list:
    """The names of the FMU's recorded signals that move (run_isolated adds its own entries)."""
    return [n for n, v in r.items() if n != "time" and isinstance(v, list) and np.max(np.abs(v)) > 0]


def _rel(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(b))), 1e-300))


def _spec(fmu: Path) -> dict:
    with zipfile.ZipFile(fmu) as z:
        inp = np.genfromtxt(io.BytesIO(z.read(f"{REF}/{fmu.stem}_in.csv")), delimiter=",", names=True)
        stop = float(fromstring(z.read("modelDescription.xml")).find("DefaultExperiment").get("stopTime"))
    return dict(stop=stop, step=1e-3, input={n: inp[n].tolist() for n in inp.dtype.names})


@pytest.mark.parametrize("model", MODELS)
def test_validates_and_carries_sources(builds, model):
    from fmpy.validation import validate_fmu

    fmu = builds(model)[1]
    assert validate_fmu(str(fmu)) == []
    with zipfile.ZipFile(fmu) as z:
        names = set(z.namelist())
        bd = fromstring(z.read("sources/buildDescription.xml"))
    listed = {f.get("name") for f in bd.iter("SourceFile")}
    assert listed == {n[len("sources/"):] for n in names if n.startswith("sources/") and n.endswith(".c")}
    assert "fmi3Functions.c" in listed and "fmi2Functions.c" not in listed
    assert [lib.get("name") for lib in bd.iter("Library")] == ["m"]
    assert f"binaries/x86_64-linux/{model}.so" in names


@pytest.mark.parametrize("model", MODELS)
def test_description_matches_fmi2(builds, model):
    """Every FMI 2.0 variable has its FMI 3.0 twin (same value reference, name, causality,
    variability, initial, unit, start, min, max, derivative) and the same ModelStructure."""
    from fmpy import read_model_description

    f2, f3 = builds(model)
    md2, md3 = read_model_description(str(f2)), read_model_description(str(f3))
    v3 = {v.valueReference: v for v in md3.modelVariables}
    for v in md2.modelVariables:
        w = v3[v.valueReference]
        assert (w.name, w.causality, w.variability, w.initial, w.unit, w.start, w.min, w.max) == \
            (v.name, v.causality, v.variability, v.initial, v.unit, v.start, v.min, v.max), v.name
        assert w.type == {"Real": "Float64", "Integer": "Int32"}[v.type], v.name
        assert (w.derivative and w.derivative.name) == (v.derivative and v.derivative.name), v.name
    for attr in ("outputs", "derivatives", "initialUnknowns"):
        a = [(u.variable.name, sorted(d.name for d in u.dependencies or [])) for u in getattr(md2, attr)]
        b = [(u.variable.name, sorted(d.name for d in u.dependencies or [])) for u in getattr(md3, attr)]
        assert a == b, attr
    assert md3.numberOfEventIndicators == md2.numberOfEventIndicators
    assert (md3.defaultExperiment.stopTime, md3.defaultExperiment.stepSize) == \
        (md2.defaultExperiment.stopTime, md2.defaultExperiment.stepSize)


@pytest.mark.parametrize("model", MODELS)
def test_cosimulation_equals_fmi2(builds, model):
    f2, f3 = builds(model)
    spec = _spec(f3)
    r2 = run_isolated("torsionchain.native.runners:simulate", dict(spec, fmu=str(f2)))
    r3 = run_isolated("torsionchain.native.runners:simulate", dict(spec, fmu=str(f3)))
    assert r3["time"] == r2["time"]
    moving = _outputs(r2)
    assert moving, "the reference experiment moves nothing"
    for n in moving:
        assert _rel(r3[n], r2[n]) <= CS_RTOL, n


@pytest.mark.parametrize("model", ("GearTrainTorque", "DCServoMotor"))
def test_model_exchange_equals_fmi2(builds, model):
    """Model Exchange through CVode (the motors' time events, the chain's event indicators)."""
    f2, f3 = builds(model)
    spec = dict(_spec(f3), fmi_type="ModelExchange", rtol=ME_RTOL, stop=1.0)   # the run-up's first second
    r2 = run_isolated("torsionchain.native.runners:simulate", dict(spec, fmu=str(f2)))
    r3 = run_isolated("torsionchain.native.runners:simulate", dict(spec, fmu=str(f3)))
    assert len(r3["time"]) == len(r2["time"])
    moving = _outputs(r2)
    assert moving
    for n in moving:
        assert _rel(r3[n], r2[n]) <= ME_RTOL, n


def test_a_train_builds_and_validates(tmp_path):
    """A user's train (tests/data/two_mesh_train.toml) as FMI 3.0 FMUs of both variants
    (native.build_fmi3_spec): fmpy validates them and their variables are the FMI 2.0 train FMU's."""
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu
    from torsionchain.fmu.train_build import spec_from_file
    from torsionchain.native.train import build_fmi3_spec, native_train_description

    spec = spec_from_file(Path(__file__).parent / "data" / "two_mesh_train.toml", "TwoMesh")
    paths = build_fmi3_spec(spec, tmp_path, platforms=(LINUX64,))
    assert [p.name for p in paths] == [f"{spec.name}_Torque.fmu", f"{spec.name}_FixedEnd.fmu"]
    for variant, fmu in zip(("Torque", "FixedEnd"), paths):
        xml2, _ = native_train_description(spec, variant)
        assert validate_fmu(str(fmu)) == []
        (tmp_path / "md2.xml").write_text(xml2)
        names2 = [v.name for v in read_model_description(str(tmp_path / "md2.xml")).modelVariables]
        md3 = read_model_description(str(fmu))
        assert md3.fmiVersion == "3.0" and [v.name for v in md3.modelVariables][:len(names2)] == names2


@pytest.mark.slow
def test_build_fmi3_switch_of_the_cli(tmp_path):
    """``torsionchain build --params F --no-native --fmi3``: the train's pythonfmu FMUs and its two FMI 3.0
    FMUs (OUT/fmi3), printed, each FMI 3.0 with its x86_64-linux binary."""
    import subprocess
    import sys

    data = Path(__file__).parent / "data" / "two_mesh_train.toml"
    r = subprocess.run([sys.executable, "-m", "torsionchain.cli", "build", "--params", str(data), "--name", "T",
                        "--no-native", "--fmi3", "--out", str(tmp_path)], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr
    printed = [Path(p).relative_to(tmp_path).as_posix() for p in r.stdout.split()]
    assert printed == ["T_Torque.fmu", "T_FixedEnd.fmu", "fmi3/T_Torque.fmu", "fmi3/T_FixedEnd.fmu"]
    for name in printed[2:]:
        with zipfile.ZipFile(tmp_path / name) as z:
            assert f"binaries/x86_64-linux/{Path(name).stem}.so" in z.namelist()
            assert 'fmiVersion="3.0"' in z.read("modelDescription.xml").decode()
