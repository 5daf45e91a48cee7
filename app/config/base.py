"""Constants, field types and the base model the config sections share."""

from __future__ import annotations

import ipaddress
import re
from typing import Annotated

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
)

G_EARTH = 9.80665  # [m/s^2]
ARM_SERVO_PERIOD_S = 0.002
"""The arm bridge's servo cycle [s] (docs/arm_bridge_protocol.md, app.hardware.arm_bridge)."""
ARM_WATCHDOG_CYCLES = 3
"""Servo cycles without a new VELOCITY after which the bridge brakes (the PA10's rule)."""

# Surface gravity of the asteroid presets [m/s^2] (FACTS.md; computed from mass and size).
GRAVITY_PRESETS: dict[str, float] = {
    "micro": 1e-6 * G_EARTH,
    "itokawa": 8.7e-5,
    "ryugu": 1.5e-4,
    "bennu": 8.1e-5,
    "eros": 6e-3,
    "zero": 0.0,
}
ESCAPE_VELOCITY_M_S: dict[str, float] = {
    "itokawa": 0.17,
    "ryugu": 0.37,
    "bennu": 0.20,
    "eros": 10.0,
}
"""Escape velocity from the surface of the asteroid presets [m/s] (FACTS.md); the other
presets ('micro', 'zero', 'custom') are no body, and have none."""

POSTURE_NAME = re.compile(r"[a-z][a-z0-9_]*")
# Ranges are physical, wide enough for any lab, narrow enough that the models built from a
# valid config compile and stay finite (checked by tests/config/test_config_fuzz.py).
Deg180 = Annotated[float, Field(ge=-180.0, le=180.0)]
"""An angle [deg]."""
Pos_W = Annotated[float, Field(ge=-10.0, le=10.0)]
"""A coordinate in the world frame W [m]."""
Vec6 = Annotated[list[Annotated[float, Field(ge=-1e4, le=1e4)]], Field(min_length=6, max_length=6)]
"""A wrench or offset per axis [N, N, N, N m, N m, N m]."""
Twist6 = Annotated[
    list[Annotated[float, Field(ge=-10.0, le=10.0)]], Field(min_length=6, max_length=6)
]
"""A twist (v, omega) [m/s, m/s, m/s, rad/s, rad/s, rad/s]."""

_HOST_LABEL = re.compile(r"^(?!-)[A-Za-z0-9-]{1,63}(?<!-)$")


def check_host(host: str) -> str:
    """``host`` if it is an IP address (``::``, ``127.0.0.1``, ``127.1``) or a host name."""
    try:
        ipaddress.ip_address(host)
        return host
    except ValueError:
        pass
    # a host name; the resolver's short IPv4 forms (127.1) have this syntax too
    if all(_HOST_LABEL.match(label) for label in host.removesuffix(".").split(".")):
        return host
    raise ValueError("must be an IP address or a host name")


HostName = Annotated[str, Field(min_length=1, max_length=253), AfterValidator(check_host)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
