"""``torsionchain validate``: runs the cross-validation campaign of ``validation/``.

The campaign and the Exudyn model live in the checkout's ``validation/`` folder (next to
``fmu_src/``), so this command works from an installed checkout (``pip install -e .``).
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from .cli import CLIError

__all__ = ["validation_dir", "load_campaign", "run_campaign"]


def validation_dir() -> Path:
    """``validation/`` of the checkout this package was installed from."""
    d = Path(__file__).resolve().parents[2] / "validation"
    if not (d / "campaign.py").exists():
        raise CLIError(f"validation directory = {str(d)!r}: not found; run from an editable install "
                       "of a torsionchain checkout (pip install -e .)")
    return d


def load_campaign():
    d = str(validation_dir())
    if d not in sys.path:
        sys.path.insert(0, d)
    import campaign  # noqa: PLC0415

    return campaign


def run_campaign(quick: bool = False, json_out: bool = False, out_dir=None) -> int:
    """Run the campaign, write the report, print a summary or JSON; 0 if every check passed."""
    campaign = load_campaign()
    res = campaign.run(quick=quick, progress=True)
    out = Path(out_dir) if out_dir else validation_dir() / "report"
    paths = campaign.write_report(res, out)
    if json_out:
        print(json.dumps({"passed": res.passed, "checks": [c.as_dict() for c in res.checks],
                          "exudyn_sweep": res.exudyn_sweep, "wall_time_s": res.timings,
                          "report": [str(p) for p in paths]}, indent=2))
    else:
        for c in res.checks:
            flag = "ok  " if c.passed else "FAIL"
            print(f"{flag} {c.backend:12s} {c.name:62s} rel {c.max_rel_error:.2e} (tol {c.tolerance:.1e})")
        print(f"report: {paths[0]}")
    return 0 if res.passed else 1
