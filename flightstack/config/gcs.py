"""Schema of the ``gcs`` section of ``config/stack.yaml``: the MAVLink 2 ground-station link.

The link is one UDP socket. Telemetry goes to ``link.remote_host:remote_port`` (where a
ground station listens, e.g. ``mavproxy.py --master=udpin:127.0.0.1:14550``) and to every
peer that sent us a valid packet recently. Loopback (127.0.0.1) by default: on the robot, set
the addresses of the network to the ground PC explicitly.

**A LAN address needs a key.** Anyone who can reach the socket can command the vehicle unless
packets are signed, so a ``link.bind_host`` that is not a loopback address (``0.0.0.0``
included) is refused at load without ``signing.key_file``, unless ``link.allow_unsigned_lan``
says so explicitly (as ``links.mocap.allow_lan`` does for the MoCap client).

``parameters`` maps each MAVLink parameter id (at most 16 characters, ``[A-Z0-9_]``) to the
dotted path of a numeric config leaf (``control.position.kp_n_per_m[0]``); the path is checked
against the loaded configuration when the link is built.
"""

from __future__ import annotations

import ipaddress
import re
from dataclasses import dataclass

from ..core.validate import param

_PARAM_ID = re.compile(r"[A-Z][A-Z0-9_]{0,15}")
_MSG_NAME = re.compile(r"[A-Z][A-Z0-9_]*")


def _check_ip(key: str, host: str) -> None:
    try:
        ipaddress.ip_address(host)
    except ValueError:
        raise ValueError(f"{key} '{host}': expected an IP address such as 127.0.0.1") from None


def is_loopback(host: str) -> bool:
    """True for 127.0.0.0/8 and ::1; False for any other address, the wildcards included."""
    return ipaddress.ip_address(host).is_loopback


def unsigned_lan_refusal(link: GcsLinkConfig, signed: bool) -> str | None:
    """Why this link may not be bound without a key (None: it may)."""
    if signed or link.allow_unsigned_lan or is_loopback(link.bind_host):
        return None
    return (
        f"link.bind_host '{link.bind_host}' is not a loopback address and there is no signing "
        "key: anyone on that network could command the vehicle; set gcs.signing.key_file "
        "(docs/operations.md), or gcs.link.allow_unsigned_lan: true to accept an open link"
    )


@dataclass(frozen=True)
class GcsLinkConfig:
    bind_host: str = param("-", doc="local address of the UDP socket (127.0.0.1: loopback only)")
    bind_port: int = param("-", 0, 65535, "local UDP port (0: any free port)")
    remote_host: str = param("-", doc="address of the ground station telemetry is sent to")
    remote_port: int = param("-", 0, 65535, "its UDP port (14550 by convention; 0: peers only)")
    peer_timeout_s: float = param("s", 1, 3600, "a peer silent this long gets no more telemetry")
    max_peers: int = param("-", 1, 16, "ground stations served at once, besides the remote")
    max_datagrams_per_step: int = param("-", 1, 10000, "datagrams read per run; the rest wait")
    allow_unsigned_lan: bool = param(
        "-",
        doc="true: bind_host may be a non-loopback address with no signing key (an open link, "
        "logged as a warning); false: such an address needs signing.key_file",
    )

    def __post_init__(self) -> None:
        _check_ip("bind_host", self.bind_host)
        _check_ip("remote_host", self.remote_host)


@dataclass(frozen=True)
class TelemetryConfig:
    """Stream rates, in Hz of the stack's clock; 0 turns a stream off."""

    heartbeat_hz: float = param("Hz", 0, 10, "HEARTBEAT (ground stations expect 1 Hz)")
    sys_status_hz: float = param("Hz", 0, 50, "SYS_STATUS: load, sensor health, battery, errors")
    attitude_hz: float = param("Hz", 0, 100, "ATTITUDE_QUATERNION (NED/FRD, see gcs/frames.py)")
    local_position_hz: float = param("Hz", 0, 100, "LOCAL_POSITION_NED")
    battery_hz: float = param("Hz", 0, 10, "BATTERY_STATUS")
    propellers_hz: float = param("Hz", 0, 50, "ESC_TELEMETRY_1_TO_4 and _5_TO_8 (rpm, current)")
    probe_hz: float = param("Hz", 0, 100, "DEBUG_VECT 'ec': w_l, w_w, contact + 2 weld")
    probe_named_hz: float = param("Hz", 0, 100, "NAMED_VALUE_FLOAT 'ec_w_l', 'ec_w_w'")
    statustext_per_s: float = param("1/s", 0, 50, "STATUSTEXT from events; more are dropped")
    param_values_per_step: int = param("-", 1, 1000, "PARAM_VALUE sent per run for a list")


@dataclass(frozen=True)
class SigningConfig:
    key_file: str = param(
        "-",
        doc="file holding the 32-byte key (raw, or 64 hex digits), owned by the daemon's user "
        "and readable by it only (mode 0600 or 0400); empty: no signing",
    )
    link_id: int = param("-", 0, 255, "link id of the signatures this vehicle sends")
    new_stream_window_s: float = param(
        "s", 1, 3600, "a new signed stream may be this much older than our clock (else replay)"
    )
    allow_unsigned: tuple[str, ...] = param(
        "-", doc="messages accepted unsigned while a key is set (e.g. RADIO_STATUS); default none"
    )

    def __post_init__(self) -> None:
        for name in self.allow_unsigned:
            if not _MSG_NAME.fullmatch(name):
                raise ValueError(f"signing.allow_unsigned: '{name}' is not a MAVLink message name")
        if {"COMMAND_LONG", "COMMAND_INT", "PARAM_SET", "SETUP_SIGNING"} & set(self.allow_unsigned):
            raise ValueError("signing.allow_unsigned: commands and parameters must be signed")


@dataclass(frozen=True)
class GcsConfig:
    system_id: int = param("-", 1, 255, "MAVLink system id of the vehicle")
    component_id: int = param("-", 1, 255, "MAVLink component id (1: autopilot)")
    link: GcsLinkConfig
    telemetry: TelemetryConfig
    signing: SigningConfig
    stale_s: float = param("s", 0.01, 10, "an input older than this is reported unhealthy")
    command_retry_s: float = param(
        "s", 0, 10, "a resent COMMAND_LONG (confirmation > 0) within this is acknowledged again"
    )
    parameters: dict[str, str] = param("-", doc="MAVLink parameter id -> config path")

    def __post_init__(self) -> None:
        why = unsigned_lan_refusal(self.link, signed=bool(self.signing.key_file))
        if why:
            raise ValueError(why)
        for name in self.parameters:
            if not _PARAM_ID.fullmatch(name):
                raise ValueError(
                    f"parameters: '{name}' is not a MAVLink parameter id (1-16 of A-Z 0-9 _, "
                    "starting with a letter)"
                )
