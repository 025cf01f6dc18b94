"""A ground-station link on a non-loopback address needs a signing key or an explicit opt-in:
the config refuses it at load (naming the file and the key), the server before it makes a
socket. No test here binds anything but loopback: the server's socket is a recording fake."""

from __future__ import annotations

import logging
import re
import types
from dataclasses import replace
from pathlib import Path

import pytest
import yaml
from gcs_helpers import gcs_config, stack

from flightstack.config.stack import load_stack
from flightstack.core.validate import ConfigError
from flightstack.gcs import server as server_module
from flightstack.gcs.params import ParameterStore
from flightstack.gcs.server import GcsServer, UnsignedLanRefused

ROOT = Path(__file__).resolve().parents[2]
KEY = bytes(range(32))
LAN = ["0.0.0.0", "10.0.0.5", "192.168.1.20", "::", "fe80::1"]


def stack_file(tmp_path: Path, link: dict, key_file: str = "") -> Path:
    data = yaml.safe_load((ROOT / "config/stack.yaml").read_text())
    data["gcs"]["link"].update(link)
    data["gcs"]["signing"]["key_file"] = key_file
    path = tmp_path / "stack.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.mark.parametrize("host", LAN)
def test_config_refuses_a_lan_address_without_key_naming_file_and_key(tmp_path, host):
    path = stack_file(tmp_path, {"bind_host": host})
    with pytest.raises(ConfigError) as e:
        load_stack(path)
    (issue,) = e.value.issues
    assert issue.file == str(path) and issue.key == "gcs"
    assert f"link.bind_host '{host}' is not a loopback address" in issue.message
    assert "gcs.signing.key_file" in issue.message and "allow_unsigned_lan" in issue.message
    assert str(e.value).startswith(f"{path}: gcs: link.bind_host")


@pytest.mark.parametrize("host", ["127.0.0.1", "127.0.0.2", "::1"])
def test_config_accepts_loopback_without_key(tmp_path, host):
    assert load_stack(stack_file(tmp_path, {"bind_host": host})).gcs.link.bind_host == host


def test_config_accepts_a_lan_address_with_a_key_or_the_opt_in(tmp_path):
    signed = load_stack(stack_file(tmp_path, {"bind_host": "10.0.0.5"}, key_file="/k"))
    assert signed.gcs.signing.key_file == "/k" and not signed.gcs.link.allow_unsigned_lan
    opened = load_stack(stack_file(tmp_path, {"bind_host": "10.0.0.5", "allow_unsigned_lan": True}))
    assert opened.gcs.link.allow_unsigned_lan and opened.gcs.signing.key_file == ""


def test_the_opt_in_is_a_required_key(tmp_path):
    data = yaml.safe_load((ROOT / "config/stack.yaml").read_text())
    assert data["gcs"]["link"]["allow_unsigned_lan"] is False  # the shipped value
    del data["gcs"]["link"]["allow_unsigned_lan"]
    path = tmp_path / "stack.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=re.escape("gcs.link.allow_unsigned_lan: missing key")):
        load_stack(path)


class FakeSocket:
    """Stands for the server's UDP socket: records what it would bind, binds nothing."""

    def __init__(self, made: list[FakeSocket]):
        self.bound = None
        made.append(self)

    def setblocking(self, flag):
        pass

    def bind(self, addr):
        self.bound = addr

    def close(self):
        pass


@pytest.fixture
def fake_socket(monkeypatch) -> list[FakeSocket]:
    """The sockets the server made (fakes), in order."""
    made: list[FakeSocket] = []
    fake = types.SimpleNamespace(
        socket=lambda family, kind: FakeSocket(made), AF_INET=2, SOCK_DGRAM=2
    )
    monkeypatch.setattr(server_module, "socket", fake)
    return made


def lan_config(host: str = "10.0.0.5", allow_unsigned_lan: bool = False):
    """A config the loader accepts (a key file is named), on a LAN address."""
    cfg = gcs_config(remote_port=0)
    cfg = replace(cfg, signing=replace(cfg.signing, key_file="/k"))
    link = replace(cfg.link, bind_host=host, allow_unsigned_lan=allow_unsigned_lan)
    return replace(cfg, link=link)


@pytest.mark.parametrize("host", ["0.0.0.0", "10.0.0.5"])
def test_server_refuses_a_lan_address_without_key_before_making_a_socket(fake_socket, host):
    with pytest.raises(UnsignedLanRefused, match=re.escape(f"'{host}' is not a loopback address")):
        GcsServer(lan_config(host), ParameterStore(stack()), None)
    assert fake_socket == []


def test_server_binds_a_lan_address_with_a_key(fake_socket, caplog):
    with caplog.at_level(logging.WARNING, logger=server_module.__name__):
        srv = GcsServer(lan_config(), ParameterStore(stack()), KEY)
    assert [s.bound for s in fake_socket] == [("10.0.0.5", 0)] and srv.signing
    assert caplog.records == []
    with pytest.raises(UnsignedLanRefused):  # the key cannot be taken away there either
        srv.set_key(None, armed=False)
    assert srv.signing


def test_server_binds_a_lan_address_unsigned_only_with_the_opt_in_and_warns(fake_socket, caplog):
    with caplog.at_level(logging.WARNING, logger=server_module.__name__):
        srv = GcsServer(lan_config(allow_unsigned_lan=True), ParameterStore(stack()), None)
    assert [s.bound for s in fake_socket] == [("10.0.0.5", 0)] and not srv.signing
    (rec,) = caplog.records
    assert rec.levelno == logging.WARNING
    assert "10.0.0.5:0 without signing" in rec.getMessage()
    assert "anyone on that network can command the vehicle" in rec.getMessage()


def test_server_on_loopback_needs_no_key_and_does_not_warn(caplog):
    with caplog.at_level(logging.WARNING, logger=server_module.__name__):
        srv = GcsServer(gcs_config(remote_port=0), ParameterStore(stack()), None)
    try:
        assert srv.address[0] == "127.0.0.1" and not srv.signing
    finally:
        srv.close()
    assert caplog.records == []
