"""``python -m othex_ground.analyze LOG --out DIR`` (the same as ``flightstack analyze``)."""

import sys

from .cli import main

sys.exit(main())
