"""The platforms the native FMUs and the C host are compiled for, and how their programs run here.

* :data:`LINUX64` -- Linux x86-64, this machine: the system C compiler (``$CC``, gcc, cc, clang);
* :data:`WIN64` -- Windows x86-64: mingw-w64 (``x86_64-w64-mingw32-gcc``, Debian's
  ``gcc-mingw-w64-x86-64``), its programs run under wine (Debian's ``wine64``), which loads the
  DLLs as Windows does (LLP64: 32-bit ``long``; LoadLibrary; the msvcrt C library);
* :data:`AARCH64` -- Linux aarch64: ``aarch64-linux-gnu-gcc`` with ``-ffp-contract=off`` (gcc
  fuses multiply-adds on aarch64 by default, which rounds differently from x86-64), its programs run
  under ``qemu-aarch64`` with the cross C library (Debian's ``gcc-aarch64-linux-gnu``,
  ``qemu-user``).  FMI 2.0 names no ``binaries/`` folder for it (FMI 3.0 does: ``aarch64-linux``).

:func:`compiler` finds a platform's compiler (``$CC`` for Linux x86-64, ``$TC_CC_WIN64``,
``$TC_CC_AARCH64`` for the others), :func:`missing` says in one line what is not installed,
:func:`run_prefix` and :func:`run_env` give the command prefix and environment that run one of its
programs here (wine gets its own prefix folder, :func:`wine_prefix`, quiet and without the Mono and
Gecko installers), :func:`prepare` readies it (a wineserver kept alive between programs).
"""
from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Platform", "LINUX64", "WIN64", "AARCH64", "PLATFORMS", "compiler", "missing", "run_prefix",
           "run_env", "wine_prefix", "keep_wineserver", "prepare"]


@dataclass(frozen=True)
class Platform:
    """One target: its name, FMI 2.0 folder, compiler, file suffixes, flags and how to run it here."""

    name: str                 #: the name used here (FMI 2.0's folder name where it has one)
    fmi2_dir: str | None      #: FMI 2.0 ``binaries/`` folder; None where FMI 2.0 names none
    cc: tuple                 #: compilers tried in order (the first found is used)
    cc_env: str               #: the environment variable that names another compiler
    lib_ext: str              #: suffix of a shared library
    exe_ext: str              #: suffix of a program
    lib_flags: tuple          #: flags for a shared library (besides -O2 -shared and the warnings)
    host_flags: tuple         #: flags for the C host program
    host_libs: tuple          #: libraries of the C host program
    runner: tuple             #: programs that run its executables here (empty: run natively)
    packages: str             #: the Debian packages that provide the compiler and the runner


LINUX64 = Platform("linux64", "linux64", ("gcc", "cc", "clang"), "CC", ".so", "", ("-fPIC",), (), ("-ldl",),
                   (), "gcc")
WIN64 = Platform("win64", "win64", ("x86_64-w64-mingw32-gcc",), "TC_CC_WIN64", ".dll", ".exe",
                 # C99 printf/strtod (the log's numbers as on Linux); no libgcc DLL to ship
                 ("-D__USE_MINGW_ANSI_STDIO=1", "-static-libgcc"),
                 ("-D__USE_MINGW_ANSI_STDIO=1", "-static-libgcc"), (), ("wine",),
                 "gcc-mingw-w64-x86-64 wine64")
#: the cross C library that qemu-aarch64 loads the programs' libraries from (Debian's layout)
AARCH64_SYSROOT = "/usr/aarch64-linux-gnu"
AARCH64 = Platform("aarch64-linux", None, ("aarch64-linux-gnu-gcc",), "TC_CC_AARCH64", ".so", "",
                   ("-fPIC", "-ffp-contract=off"), ("-ffp-contract=off",), ("-ldl",),
                   ("qemu-aarch64", "-L", AARCH64_SYSROOT), "gcc-aarch64-linux-gnu qemu-user")
PLATFORMS = {p.name: p for p in (LINUX64, WIN64, AARCH64)}


def compiler(platform: Platform = LINUX64) -> str | None:
    """The C compiler of ``platform`` (its environment variable if that names a program found,
    else the first of ``platform.cc`` on the PATH), as an absolute path; None if none."""
    named = os.environ.get(platform.cc_env, "")
    first = shlex.split(named)[0] if shlex.split(named) else ""
    if first and shutil.which(first):
        return shutil.which(first)
    for name in platform.cc:
        path = shutil.which(name)
        if path:
            return path
    return None


def missing(platform: Platform, run: bool = False) -> str | None:
    """One line saying what ``platform`` lacks here (its compiler; with ``run`` also what runs its
    programs), with the packages to install; None when nothing is missing."""
    lacks = [] if compiler(platform) else [platform.cc[0]]
    if run and platform.runner and not shutil.which(platform.runner[0]):
        lacks.append(platform.runner[0])
    if run and platform is AARCH64 and not (Path(AARCH64_SYSROOT) / "lib").is_dir():
        lacks.append(f"the aarch64 C library ({AARCH64_SYSROOT}/lib)")
    if not lacks:
        return None
    return f"{platform.name}: no {' and no '.join(lacks)} (apt-get install {platform.packages})"


def wine_prefix() -> Path:
    """The wine prefix the programs run in: ``$WINEPREFIX`` if set, else
    ``~/.cache/torsionchain/wine`` (created by wine at the first run, some 0.7 GB and 7 s once)."""
    if os.environ.get("WINEPREFIX"):
        return Path(os.environ["WINEPREFIX"])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "torsionchain" / "wine"


def run_prefix(platform: Platform) -> list:
    """The command prefix that runs a ``platform`` program here (``[]``: run it directly)."""
    return list(platform.runner)


def run_env(platform: Platform) -> dict:
    """The environment variables a ``platform`` program needs here (on top of the caller's)."""
    if platform is WIN64:
        prefix = wine_prefix()
        prefix.parent.mkdir(parents=True, exist_ok=True)
        return {"WINEPREFIX": str(prefix), "WINEDEBUG": "-all", "WINEDLLOVERRIDES": "mscoree,mshtml=;winedbg.exe=d"}
    return {}


_wine_ready = [0.0]     # when keep_wineserver last readied the session (time.monotonic)


def keep_wineserver(seconds: int = 120) -> None:
    """Start (or keep) the prefix's wineserver for ``seconds`` after its last program ends, so that
    several programs in a row share one wine session (a cold start costs about 1 s each).

    A trivial program (``cmd /c exit``) is run first with no pipes: the session's services
    (services.exe, explorer.exe, ...) that wine starts for its first program live as long as the
    server and would otherwise hold that program's output pipes open, so a caller reading them
    would wait for the server to end.
    """
    env = dict(os.environ, **run_env(WIN64))
    quiet = dict(env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL)
    if not (wine_prefix() / "system.reg").is_file() and shutil.which("wineboot"):
        subprocess.run(["wineboot", "-i"], timeout=300, **quiet)            # the prefix, once (some 10 s)
    server = shutil.which("wineserver")
    if server:
        subprocess.run([server, f"-p{int(seconds)}"], timeout=60, **quiet)
    if shutil.which(WIN64.runner[0]):
        subprocess.run([*WIN64.runner, "cmd", "/c", "exit"], timeout=300, **quiet)
    _wine_ready[0] = time.monotonic()


def prepare(platform: Platform) -> None:
    """Ready to run ``platform`` programs: for Windows a wine session started beforehand, detached
    from any pipes (:func:`keep_wineserver`; again only when the last one may have ended)."""
    if platform is WIN64 and time.monotonic() - _wine_ready[0] > 30.0:
        keep_wineserver()
