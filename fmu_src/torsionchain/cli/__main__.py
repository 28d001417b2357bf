"""``python -m torsionchain.cli``: the same as the ``torsionchain`` command."""
import sys

from . import main

sys.exit(main())
