"""Cross-validation of the core against the FMUs (fmpy) and an independent Exudyn model.

The folder ``validation/`` of the checkout is installed as the package ``torsionchain.validation``
(setuptools ``package-dir`` in ``pyproject.toml``), so an installed wheel needs no checkout.

* :mod:`.campaign` -- the comparisons (:func:`~.campaign.run`) and the report
  (:func:`~.report.write_report`);
* :mod:`.exudyn_model` -- the physical four-mass model in Exudyn (the optional ``validation``
  extra: ``pip install 'torsionchain[validation]'``);
* :mod:`.fmu_runner` -- one FMU run in a fresh process;
* :mod:`.servo_checks` -- the servo axis (:mod:`torsionchain.servo`) against Exudyn
  (:mod:`.exudyn_servo`: the controller as user functions on the rotor node).

:func:`run_campaign` runs the campaign and writes the report; the command line
(``torsionchain validate``) prints its result.  Importing this package does not import Exudyn.
"""
from __future__ import annotations

import sys
from pathlib import Path

from ..params import ParameterError

__all__ = ["default_report_dir", "run_campaign", "result_dict"]


def default_report_dir() -> Path:
    """The report's default folder.

    ``validation/report/`` of the checkout when this package runs from a checkout (an editable
    install: the folder holding this file sits next to ``pyproject.toml`` and ``fmu_src/``), else
    ``./validation_report`` in the working directory (an installed wheel has no checkout).
    """
    here = Path(__file__).resolve().parent
    root = here.parent
    if (root / "pyproject.toml").is_file() and (root / "fmu_src" / "torsionchain").is_dir():
        return here / "report"
    return Path.cwd() / "validation_report"


def run_campaign(quick: bool = False, out_dir=None, progress: bool = True, fmu_dir=None):
    """Run the campaign and write its report.

    Parameters
    ----------
    quick : bool
        Shortened runs (the test suite's variant).
    out_dir : path, optional
        Report folder; default :func:`default_report_dir`.
    progress : bool
        A progress bar on stderr.
    fmu_dir : path, optional
        Folder of prebuilt FMUs; default: built into a temporary folder.

    Returns
    -------
    (CampaignResult, list of Path)
        The checks (``result.passed``) and the report's files (``summary.md`` first).

    Raises
    ------
    ParameterError
        Exudyn is missing (the ``validation`` extra) or ``out_dir`` cannot be written.
    """
    from . import campaign  # noqa: PLC0415

    try:
        from . import exudyn_model  # noqa: F401, PLC0415
    except ImportError as exc:
        raise ParameterError("validation", "exudyn",
                             f"{exc}; install it with: pip install 'torsionchain[validation]'") from None
    out = Path(out_dir) if out_dir is not None else default_report_dir()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError("out_dir", str(out), f"cannot create the report folder: {exc.strerror}") from None
    res = campaign.run(quick=quick, fmu_dir=fmu_dir, progress=progress)
    if not quick:
        # backlash and friction: Exudyn with the same links, ~90 s; left out of --quick
        from .nonlinear_checks import nonlinear_checks  # noqa: PLC0415

        if progress:
            print("backlash and friction checks (Exudyn) ...", file=sys.stderr, flush=True)
        res.checks.extend(nonlinear_checks(quick=False, fmus=res.fmus))
        # the servo axis: the exact sampled closed loop vs Exudyn on the paper's 8 s run-up, ~2 min
        from .servo_checks import servo_checks  # noqa: PLC0415

        if progress:
            print("servo axis checks (Exudyn) ...", file=sys.stderr, flush=True)
        res.checks.extend(servo_checks(quick=False))
    from .report import write_report  # noqa: PLC0415

    return res, write_report(res, out)


def result_dict(res, paths=()) -> dict:
    """The ``validate --json`` document of a campaign result (see :func:`.report.result_dict`)."""
    from .report import result_dict as _doc  # noqa: PLC0415

    return _doc(res, paths)
