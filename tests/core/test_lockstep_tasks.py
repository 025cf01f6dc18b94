"""Pipelined lockstep needs ``fc_ack`` between the device readers and the arm link: checked
on the configuration before anything is opened."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from flightstack.app import check_lockstep_tasks
from flightstack.config.stack import load_stack
from flightstack.core.executive import WiringError

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def cfg():
    return load_stack(ROOT / "config/stack.yaml")


def _with_order(cfg, name: str, order: int):
    return replace(cfg, tasks={**cfg.tasks, name: replace(cfg.tasks[name], order=order)})


def test_the_repository_config_places_fc_ack(cfg) -> None:
    check_lockstep_tasks(cfg)


def test_a_missing_fc_ack_is_refused(cfg) -> None:
    tasks = {n: t for n, t in cfg.tasks.items() if n != "fc_ack"}
    with pytest.raises(WiringError, match="fc_ack is not in tasks"):
        check_lockstep_tasks(replace(cfg, tasks=tasks))


@pytest.mark.parametrize(("name", "order"), [("fc_ack", 0), ("fc_ack", 50), ("ec_link", 60)])
def test_an_fc_ack_out_of_place_is_refused(cfg, name: str, order: int) -> None:
    with pytest.raises(WiringError, match=r"tasks\.fc_ack\.order"):
        check_lockstep_tasks(_with_order(cfg, name, order))


def test_without_the_tk3_tasks_there_is_nothing_to_check(cfg) -> None:
    tasks = {n: t for n, t in cfg.tasks.items() if n not in ("fc_tx", "fc_ack")}
    check_lockstep_tasks(replace(cfg, tasks=tasks))
