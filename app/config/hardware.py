"""Config sections of the real hardware's drivers (F/T sensor, arm bridge)."""

from __future__ import annotations

from typing import Annotated

from pydantic import (
    Field,
)

from app.config.base import HostName, _Model

# --------------------------------------------------------------------------- hardware


class NetFTConfig(_Model):
    host: HostName = "192.168.1.1"
    rdt_port: Annotated[int, Field(ge=1, le=65535)] = 49152
    http_port: Annotated[int, Field(ge=1, le=65535)] = 80
    counts_per_force: Annotated[float, Field(ge=1e-3, le=1e9)] | None = None
    """Counts per N; None: read cfgcpf from the box's netftapi2.xml."""
    counts_per_torque: Annotated[float, Field(ge=1e-3, le=1e9)] | None = None
    """Counts per N m; None: read cfgcpt from netftapi2.xml."""
    timeout_s: Annotated[float, Field(gt=0.0, le=10.0)] = 0.5


class ArmBridgeConfig(_Model):
    """The arm bridge (docs/arm_bridge_protocol.md, version 2)."""

    host: HostName = "192.168.1.2"
    """The bridge's address: also the exact address its state must come from."""
    command_port: Annotated[int, Field(ge=1, le=65535)] = 50010
    """The bridge's UDP port: commands go to it, its state comes from it."""
    state_port: Annotated[int, Field(ge=0, le=65535)] = 50011
    """Local port the session sends from and the state comes back to (0: any free port)."""
    timeout_s: Annotated[float, Field(gt=0.0, le=10.0)] = 0.5
    """How long start waits for the bridge's first state, and RELEASE for its answer [s]."""
    ack_window: Annotated[int, Field(ge=1, le=1000)] = 10
    """Commands that may be in flight unacknowledged before it is a fault (one command per
    control cycle: 10 at loop.rate_hz 1000 is 10 ms, 5 servo cycles)."""
    max_lost_fraction: Annotated[float, Field(ge=0.0, le=1.0)] = 0.05
    """Stop when more than this fraction of the bridge's states were lost or bad over the
    last second [-]."""


class HardwareConfig(_Model):
    netft: NetFTConfig = NetFTConfig()
    arm_bridge: ArmBridgeConfig = ArmBridgeConfig()
    fake_arm_missed_cycles: Annotated[int, Field(ge=1, le=1000)] = 3
    """--rig fake-hardware: 2 ms servo cycles without a command before the fake arm brakes
    (3 is the PA10's rule; raise it on a loaded development machine)."""
