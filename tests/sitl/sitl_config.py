"""Stack configurations of the SITL tests (``Sitl(configure=...)``)."""

from __future__ import annotations

from dataclasses import replace

from flightstack.config.stack import StackConfig

LINK_TASKS = ("fc_rx", "fc_tx", "fc_ack", "mocap_link", "ec_link", "arm_link")


def links_only(cfg: StackConfig) -> StackConfig:
    """The link tasks alone; the actuator commands are published by the test itself."""
    tasks = {n: t for n, t in cfg.tasks.items() if n in LINK_TASKS}
    bus = replace(cfg.bus, external_inputs=("motors/cmd", "motors/control", "arm/cmd"))
    return replace(cfg, tasks=tasks, bus=bus)
