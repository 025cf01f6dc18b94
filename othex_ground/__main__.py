"""``python -m othex_ground <command>``: the same as ``flightstack <command>`` for the ground
commands (``status``, ``sitl``, ``analyze``, ``plan``)."""

import sys

from .cli import main

sys.exit(main())
