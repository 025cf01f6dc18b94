"""Seeded random streams, one per consumer.

Every random draw of the plant comes from a ``numpy.random.Generator`` made here from the
scenario's seed and a fixed stream number, so that the streams are independent of each other:
turning one sensor's noise on (or changing its rate) never changes another sensor's samples,
and a run is reproduced exactly by its seed.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

STREAM_IDS = {
    "imu": 1,
    "mocap": 2,
    "ec": 3,
    "wind": 4,
    "motors": 5,
    "servos": 6,
    "mocap_occlusion": 7,
}


def stream(seed: int, name: str) -> np.random.Generator:
    """The generator of stream ``name`` for ``seed``."""
    seq = np.random.SeedSequence(seed, spawn_key=(STREAM_IDS[name],))
    return np.random.Generator(np.random.PCG64(seq))


def plain(cfg):
    """A configuration section's values as plain attributes (a ``config.Node`` answers
    attribute reads through ``__getattr__``, i.e. a caught exception each: too slow for
    values read at sensor rates). Any other object is returned as it is."""
    keys = getattr(cfg, "keys", None)
    if callable(keys):
        return SimpleNamespace(**{k: getattr(cfg, k) for k in keys()})
    return cfg
