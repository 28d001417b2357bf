"""The coupled system as an SSP 1.0 archive: ``SystemStructure.ssd`` + the two FMUs.

The SSD is valid against the SSP 1.0 schema (tests/test_cosim.py validates it with the
schema fmpy ships) and carries what the common SSP tools need to run it as it is:

* Ecos and libcosim (see :mod:`torsionchain.cosim` for their quirks): the
  ``ssd:``/``ssc:``/``ssv:`` prefixes spelled out, every connection end a declared
  ``ssd:Connector``, one parameter set per component named
  :data:`~torsionchain.cosim.system.SSP_PARAMETER_SET` with the values inline;
* OMSimulator: its ``org.openmodelica`` annotations -- ``oms:SimulationInformation`` with an
  ``oms:FixedStepMaster`` of the run's step on the system (its command-line tool refuses a
  system without it), and the result file on the ``ssd:DefaultExperiment``;
* libcosim's command-line tools: the ``com.opensimulationplatform`` annotation
  ``osp:Algorithm/osp:FixedStepAlgorithm baseStepSize`` on the default experiment;
* every unit named by a connector or a parameter defined in ``ssd:Units`` (SI base
  exponents; SSP 1.0 requires the references to resolve).

:func:`write_ssp_archive` writes the archive for another tool (``torsionchain cosim
--write-ssp DIR``; ``native=True``: the native FMUs of ``<fmu_dir>/native``); :func:`write_ssp` is the
same with the choice of Ecos proxy sources.  Every entry is a regular file with mode 0644.
"""
from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

from ..fmu.variables import UNITS as FMU_UNITS
from ..hosts.fmu_files import archive_bytes
from .scenario import ensure_native_fmus
from .servo import COMMAND_INPUTS, FEEDBACK_CONNECTIONS, SERVO_FMU, is_servo
from .system import GEAR_FMU, SSP_PARAMETER_SET, CoupledSystem, _motor_fmu_model, native_dir, read_fmus

__all__ = ["ssd_text", "ssp_bytes", "write_ssp", "write_ssp_archive", "UNITS", "OMS_NS", "OSP_NS"]

OMS_NS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"
OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
#: SI base exponents (kg, m, s, A, rad) of every unit the FMUs' connectors and parameters use: the
#: FMUs' own unit table (torsionchain.fmu.variables.UNITS), so an FMU unit is always defined here
UNITS = {name: dict(base) for name, (base, _display) in FMU_UNITS.items()}


def _units_xml(prefix: str, used, indent: str) -> str:
    """``<{prefix}:Units>`` defining ``used`` (ssc:Unit with its ssc:BaseUnit exponents)."""
    rows = []
    for name in sorted(used):
        if name not in UNITS:
            raise ValueError(f"unit {name!r} has no SI definition in torsionchain.cosim.ssp.UNITS")
        exps = "".join(f' {k}="{v}"' for k, v in UNITS[name].items())
        rows.append(f'{indent}  <ssc:Unit name={quoteattr(name)}><ssc:BaseUnit{exps}/></ssc:Unit>')
    return f"{indent}<{prefix}:Units>\n" + "\n".join(rows) + f"\n{indent}</{prefix}:Units>"


def _ssv(name: str, value, unit: str | None = None) -> str:
    if isinstance(value, int) and not isinstance(value, bool):
        return f'<ssv:Parameter name={quoteattr(name)}><ssv:Integer value="{value}"/></ssv:Parameter>'
    u = f" unit={quoteattr(unit)}" if unit else ""
    return f'<ssv:Parameter name={quoteattr(name)}><ssv:Real value="{float(value)!r}"{u}/></ssv:Parameter>'


def _component(name: str, source: str, connectors, params, param_units) -> str:
    conns = "\n".join(f'          <ssd:Connector name="{c}" kind="{k}"><ssc:Real unit="{u}"/></ssd:Connector>'
                      for c, k, u in connectors)
    ps = "\n".join(f"                  {p}" for p in params)
    return f"""      <ssd:Component name="{name}" type="application/x-fmu-sharedlibrary" source={quoteattr(source)}>
        <ssd:Connectors>
{conns}
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="{SSP_PARAMETER_SET}">
                <ssv:Parameters>
{ps}
                </ssv:Parameters>
{_units_xml("ssv", param_units, " " * 16)}
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>"""


def ssd_text(system: CoupledSystem, motor_source: str, gear_source: str) -> str:
    """``SystemStructure.ssd`` (SSP 1.0) of the coupled system, parameter values inline."""
    if is_servo(system):
        return _servo_ssd_text(system, motor_source, gear_source)
    from ..fmu.model import TorqueModel  # noqa: PLC0415

    munits = {v.name: v.unit for v in _motor_fmu_model(system.motor_type).variables()}
    gunits = {v.name: v.unit for v in TorqueModel.variables()}
    mconn = [("w0", "input", "rad/s"), ("M0", "output", "N.m")]
    gconn = [("M0", "input", "N.m"), ("Mc", "input", "N.m"), ("w0", "output", "rad/s")]
    links = [("motor", "M0", "gear", "M0"), ("gear", "w0", "motor", "w0")]
    return _document(system, munits, gunits, mconn, gconn, links, motor_source, gear_source,
                     f"{system.motor_type} driving the rotor of {GEAR_FMU}")


def _servo_ssd_text(system, motor_source: str, gear_source: str) -> str:
    """The servo axis: ``ServoDrive`` (instance ``motor``) closing its loops around ``GearTrainTorque``.
    The command inputs ``phi_ref``, ``w_ref``, ``a_ref`` are declared and left unconnected: the
    master sets them at each communication point (in another tool: connect a command source)."""
    from ..fmu.model import TorqueModel  # noqa: PLC0415
    from ..fmu.servo_model import ServoDriveModel  # noqa: PLC0415

    munits = {v.name: v.unit for v in ServoDriveModel.variables()}
    gunits = {v.name: v.unit for v in TorqueModel.variables()}
    mconn = ([(n, "input", munits[n]) for n in COMMAND_INPUTS]
             + [(d, "input", munits[d]) for _, d in FEEDBACK_CONNECTIONS] + [("M0", "output", "N.m")])
    gconn = ([("M0", "input", "N.m"), ("Mc", "input", "N.m")]
             + [(g, "output", gunits[g]) for g, _ in FEEDBACK_CONNECTIONS])
    links = [("motor", "M0", "gear", "M0")] + [("gear", g, "motor", d) for g, d in FEEDBACK_CONNECTIONS]
    return _document(system, munits, gunits, mconn, gconn, links, motor_source, gear_source,
                     f"{SERVO_FMU} (sampled cascade position control) closing its loops around {GEAR_FMU}")


def _document(system, munits, gunits, mconn, gconn, links, motor_source, gear_source, description) -> str:
    reals, ints = system.motor_fmu_values()
    mu = {k: munits.get(k) for k in reals}
    gear = system.gear_fmu_values()
    gu = {k: gunits.get(k) for k in gear} | {"Mc": "N.m"}
    motor_params = [_ssv(k, v, mu[k]) for k, v in reals.items()] + [_ssv(k, v) for k, v in ints.items()]
    gear_params = [_ssv(k, v, gu[k]) for k, v in gear.items()] + [_ssv("Mc", system.Mc, "N.m")]
    motor = _component("motor", motor_source, mconn, motor_params, {u for u in mu.values() if u})
    gear = _component("gear", gear_source, gconn, gear_params, {u for u in gu.values() if u})
    used = {u for u in (*mu.values(), *gu.values()) if u} | {u for *_, u in mconn + gconn}
    conns = "\n".join(f'      <ssd:Connection startElement="{a}" startConnector="{b}" endElement="{c}" '
                      f'endConnector="{d}"/>' for a, b, c, d in links)
    h, T = repr(system.step), repr(system.stop_time)
    result = f"MotorGearTrain_{system.motor_type}_res.mat"
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    xmlns:oms="{OMS_NS}" xmlns:osp="{OSP_NS}"
    name="MotorGearTrain" version="1.0" generationTool="torsionchain">
  <ssd:System name="MotorGearTrain" description="{description}">
    <ssd:Elements>
{motor}
{gear}
    </ssd:Elements>
    <ssd:Connections>
{conns}
    </ssd:Connections>
    <ssd:Annotations>
      <ssc:Annotation type="org.openmodelica">
        <oms:Annotations>
          <oms:SimulationInformation>
            <oms:FixedStepMaster description="oms-ma" stepSize="{h}"/>
          </oms:SimulationInformation>
        </oms:Annotations>
      </ssc:Annotation>
    </ssd:Annotations>
  </ssd:System>
{_units_xml("ssd", used, "  ")}
  <ssd:DefaultExperiment startTime="0.0" stopTime="{T}">
    <ssd:Annotations>
      <ssc:Annotation type="org.openmodelica">
        <oms:Annotations>
          <oms:SimulationInformation resultFile="{result}" loggingInterval="0.0" bufferSize="1"/>
        </oms:Annotations>
      </ssc:Annotation>
      <ssc:Annotation type="com.opensimulationplatform">
        <osp:Algorithm>
          <osp:FixedStepAlgorithm baseStepSize="{h}"/>
        </osp:Algorithm>
      </ssc:Annotation>
    </ssd:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
"""


def ssp_bytes(system: CoupledSystem, fmu_dir="build", proxy: bool = False, fmus: dict | None = None) -> bytes:
    """The SSP archive (``SystemStructure.ssd`` + ``resources/<FMU>.fmu``) as bytes.

    ``proxy``: component sources ``proxyfmu://localhost?file=resources/<FMU>.fmu`` (Ecos runs
    each FMU in its own process) instead of ``resources/<FMU>.fmu``.  ``fmus``: the FMU files
    as :func:`~torsionchain.cosim.system.read_fmus` gives them (read from ``fmu_dir`` if None;
    a missing or broken FMU raises :class:`~torsionchain.params.ParameterError` naming it).
    """
    fmus = read_fmus(fmu_dir, system.motor_type) if fmus is None else fmus
    rel = {k: f"resources/{path.name}" for k, (path, _) in fmus.items()}
    src = {k: (f"proxyfmu://localhost?file={r}" if proxy else r) for k, r in rel.items()}
    members = {"SystemStructure.ssd": ssd_text(system, src["motor"], src["gear"]).encode("utf-8")}
    members.update({rel[k]: data for k, (_, data) in fmus.items()})
    return archive_bytes(members)           # regular files, 0644


def write_ssp(path, system: CoupledSystem, fmu_dir="build", proxy: bool = False) -> Path:
    """Write :func:`ssp_bytes` to ``path`` atomically; returns the path."""
    from ..files import atomic_path  # noqa: PLC0415

    data = ssp_bytes(system, fmu_dir, proxy)
    with atomic_path(path) as tmp:
        Path(tmp).write_bytes(data)
    return Path(path)


def write_ssp_archive(out, system: CoupledSystem, fmu_dir="build", native: bool = False) -> Path:
    """Write the complete SSP archive, FMUs included, for another SSP tool; returns its path.

    ``native``: pack the native (C) FMUs of ``<fmu_dir>/native`` (built there first if missing or
    stale: :func:`~torsionchain.cosim.system.ensure_native_fmus`), which need no Python where the
    SSP runs, instead of the pythonfmu FMUs of ``fmu_dir``.

    ``out`` is a file name ending in ``.ssp``, or a folder (created if missing) that gets
    ``MotorGearTrain_<motor_type>.ssp``.  The archive is :func:`ssp_bytes` with plain
    ``resources/<FMU>.fmu`` sources: Ecos, libcosim and OMSimulator read it as it is, the
    parameter values apply as the parameter set ``initialValues`` (the first and only set of
    each component), the step and the stop time are in its annotations and default experiment.
    """
    out = Path(out)
    if out.suffix.lower() != ".ssp":
        if out.exists() and not out.is_dir():
            from ..params import ParameterError  # noqa: PLC0415

            raise ParameterError("ssp", str(out), "must be a folder or a file name ending in .ssp")
        out.mkdir(parents=True, exist_ok=True)
        out = out / f"MotorGearTrain_{system.motor_type}.ssp"
    if native:
        ensure_native_fmus(fmu_dir, (system.motor_type,))
        fmu_dir = native_dir(fmu_dir)
    return write_ssp(out, system, fmu_dir, proxy=False)
