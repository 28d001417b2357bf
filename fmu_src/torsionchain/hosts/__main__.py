"""``python -m torsionchain.hosts KIND SPEC RESULT``: the child of the fmpy/libcosim runners."""
import sys

from . import _child_main, _run_child_main

_run_child_main(_child_main, sys.argv[1:])
