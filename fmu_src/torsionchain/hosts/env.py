"""The environment a non-Python FMI host needs to run this interpreter's pythonfmu FMUs (Linux).

A pythonfmu FMU embeds CPython without linking it: a C host (or libcosim) must preload
libpython and point the embedded interpreter at the right stdlib and site-packages.
Measured in ``tests/c_host/NOTES.md``.
"""
from __future__ import annotations

import os
import sys
import sysconfig
from pathlib import Path
from typing import Mapping, Sequence

__all__ = ["libpython_path", "site_packages", "fmu_host_env", "merged_env"]


def libpython_path() -> Path:
    """The shared libpython of the running interpreter (sysconfig LIBDIR/LDLIBRARY)."""
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    for key in ("LDLIBRARY", "INSTSONAME"):
        name = sysconfig.get_config_var(key) or ""
        p = Path(libdir) / name
        if name and ".so" in name and p.exists():
            return p
    raise RuntimeError(
        "no shared libpython for this interpreter (LIBDIR=%r, LDLIBRARY=%r): a non-Python "
        "host of a pythonfmu FMU needs Python built with --enable-shared"
        % (libdir, sysconfig.get_config_var("LDLIBRARY")))


def site_packages() -> list[str]:
    """purelib and platlib of the running interpreter (a venv's site-packages)."""
    paths = sysconfig.get_paths()
    out: list[str] = []
    for key in ("purelib", "platlib"):
        p = paths.get(key)
        if p and p not in out:
            out.append(p)
    return out


def _pth_paths(site_dirs: Sequence[str]) -> list[str]:
    """Folders named by plain lines of the ``.pth`` files in ``site_dirs``
    (what ``site`` would add; ``import`` lines are not run)."""
    out: list[str] = []
    for d in site_dirs:
        try:
            names = sorted(n for n in os.listdir(d) if n.endswith(".pth"))
        except OSError:
            continue
        for name in names:
            try:
                lines = Path(d, name).read_text().splitlines()
            except (OSError, UnicodeDecodeError):
                continue
            for line in lines:
                line = line.strip()
                if not line or line.startswith(("#", "import ", "import\t")):
                    continue
                p = os.path.join(d, line)
                if os.path.isdir(p) and p not in out:
                    out.append(os.path.normpath(p))
    return out


def fmu_host_env(extra_pythonpath: Sequence[str | os.PathLike] = (),
                 include_pth: bool = False) -> dict[str, str]:
    """Environment variables a non-Python FMI host needs for this interpreter's pythonfmu FMUs.

    * ``LD_PRELOAD``: libpython (the FMU's .so does not link it; without it
      dlopen fails with ``undefined symbol: _Py_NoneStruct``);
    * ``PYTHONHOME``: the base installation that libpython belongs to
      (``sys.base_prefix``); otherwise the embedded interpreter looks for
      ``python3`` on PATH and takes *its* prefix -- a different installation's
      stdlib (``No module named 'math'``) or, by luck, the right one;
    * ``PYTHONPATH``: this interpreter's site-packages (a venv's), where the
      FMU's runtime dependencies (numpy) are.  The embedded interpreter does
      not process ``.pth`` files of PYTHONPATH entries: editable installs
      (torsionchain itself) stay invisible, which checks that an FMU carries
      its own runtime; ``include_pth`` adds the folders they name after the
      site-packages.  ``extra_pythonpath`` comes last.  An FMU's own
      resources folder is inserted first by pythonfmu, so a bundled copy of a
      module wins over an installed one.

    Never point PYTHONHOME at a venv: it has no stdlib (``Fatal Python error:
    init_fs_encoding``).
    """
    home = sys.base_prefix
    if sys.base_exec_prefix != sys.base_prefix:
        home = f"{sys.base_prefix}{os.pathsep}{sys.base_exec_prefix}"
    paths = site_packages()
    if include_pth:
        paths += [p for p in _pth_paths(paths) if p not in paths]
    paths += [str(p) for p in extra_pythonpath]
    return {
        "LD_PRELOAD": str(libpython_path()),
        "PYTHONHOME": home,
        "PYTHONPATH": os.pathsep.join(paths),
    }


def merged_env(extra: Mapping[str, str] | None) -> dict[str, str]:
    """``os.environ`` with ``extra`` on top; ``LD_PRELOAD`` and ``PYTHONPATH`` are prepended to."""
    env = dict(os.environ)
    for key, value in (extra or {}).items():
        old = env.get(key)
        if key == "LD_PRELOAD" and old and value not in old.split():
            env[key] = f"{value} {old}"
        elif key == "PYTHONPATH" and old:
            env[key] = f"{value}{os.pathsep}{old}"
        else:
            env[key] = value
    return env
