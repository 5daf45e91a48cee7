"""Config sections of the experiment, the link and the console."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import (
    Field,
    field_validator,
)

from app.config.base import HostName, Twist6, _Model

# --------------------------------------------------------------------------- experiment


class PulseConfig(_Model):
    start_s: Annotated[float, Field(ge=0.0, le=3600.0)] = 0.5
    duration_s: Annotated[float, Field(gt=0.0, le=3600.0)] = 0.1
    wrench_W: Annotated[
        list[Annotated[float, Field(ge=-1e3, le=1e3)]], Field(min_length=6, max_length=6)
    ] = [0.0, 0.0, 5.0, 0.0, 0.0, 0.0]
    """Wrench added at the end tip during the pulse, in W [N, N m]."""


class ExperimentConfig(_Model):
    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")] = "free_float"
    """Short name (letters, digits, '_', '.', '-'): it names the session log file."""
    description: Annotated[str, Field(max_length=2000)] = ""
    duration_s: Annotated[float, Field(gt=0.0, le=3600.0)] = 5.0
    """Simulated duration [s]."""
    start_height_m: Annotated[float, Field(ge=0.0, le=1.0)] = 0.3
    """Clearance between the lowest foot (or probe) and the surface at start [m]."""
    settle_s: Annotated[float, Field(ge=0.0, le=10.0)] = 0.3
    """Time the arm holds still before the experiment starts (tare happens here) [s]."""
    launch_coast_s: Annotated[float, Field(ge=0.0, le=5.0)] = 0.25
    """A moving start: time the launch holds the landing velocity after its 0.4 s ramp,
    before eq. (1) takes over [s], so the arm's tracking transient (time constant
    1 / arm.ik.position_gain_1_s, 50 ms) and the limbs' swing decay (app.control.schedule)."""
    landing_velocity_m_s: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0
    """Initial velocity toward the surface (straight down in W) [m/s]."""
    initial_twist_W: Twist6 = [0.0] * 6
    """Extra initial twist of the robot base (v, omega) in W [m/s, rad/s]."""
    pulse: PulseConfig | None = None
    """Optional external force pulse at the end tip (impedance cases)."""
    reference: bool = True
    """Run the true-microgravity reference world beside the emulation."""


# --------------------------------------------------------------------------- link

LIGHT_SECONDS_PER_AU = 499.005
"""One-way light time over one astronomical unit [s]."""
ASTEROID_LIGHT_TIME_S = 960.0
"""One-way light time to an asteroid at touchdown [s]: 16 min, Hayabusa at Itokawa in
November 2005 (~1.9 AU from Earth, 1.9 x 499 s); Hayabusa2 at Ryugu (2019, ~2.2 AU) and
OSIRIS-REx at Bennu (2020, ~2.2 AU) saw 18-19 min."""
LINK_PRESETS: dict[str, tuple[float, float, float]] = {
    "lab": (0.0, 0.0, 0.0),
    "leo": (0.25, 0.01, 0.0),
    "asteroid": (ASTEROID_LIGHT_TIME_S, 0.05, 0.0),
}
"""(one-way delay [s], jitter [s], loss [-]) of the link presets; the asteroid's delay is
scaled by ``link.asteroid_time_scale`` for a lab demo."""


class LinkConfig(_Model):
    preset: Literal["lab", "leo", "asteroid", "custom"] = "lab"
    """The operator-to-robot link: 'lab' (none), 'leo' (0.25 s one way), 'asteroid' (the
    light time of ASTEROID_LIGHT_TIME_S, scaled), or 'custom' (delay_s, jitter_s, loss)."""
    asteroid_time_scale: Annotated[float, Field(ge=1e-4, le=1.0)] = 1.0 / 480.0
    """Factor on the asteroid's light time for a lab demo [-]: 1/480 turns 960 s into 2 s
    (1.0: the real 16 minutes)."""
    delay_s: Annotated[float, Field(ge=0.0, le=3600.0)] = 0.0
    """One-way delay when preset is 'custom' [s] (the shortest a packet can take)."""
    jitter_s: Annotated[float, Field(ge=0.0, le=60.0)] = 0.0
    """Extra delay per packet, uniform in [0, jitter_s], when preset is 'custom' [s]."""
    loss: Annotated[float, Field(ge=0.0, le=0.9)] = 0.0
    """Probability that a packet is lost, when preset is 'custom' [-]."""
    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] = 0
    """Seed of the link's delay and loss draws (a run is repeatable)."""
    telemetry_hz: Annotated[float, Field(ge=1.0, le=1000.0)] = 50.0
    """Telemetry packets per second sent back to the operator [Hz]."""

    @property
    def delay_jitter_loss(self) -> tuple[float, float, float]:
        """(one-way delay [s], jitter [s], loss [-]) in force."""
        if self.preset == "custom":
            return (self.delay_s, self.jitter_s, self.loss)
        delay, jitter, loss = LINK_PRESETS[self.preset]
        if self.preset == "asteroid":
            delay *= self.asteroid_time_scale
        return (delay, jitter, loss)


class ConsoleConfig(_Model):
    host: HostName = "127.0.0.1"
    """Bind address of the web console (an IP address such as ``::`` or a host name)."""
    port: Annotated[int, Field(ge=0, le=65535)] = 8080
    """TCP port of the web console (0: any free port)."""
    operator_token: Annotated[str, Field(max_length=1000)] | None = None
    """Token that unlocks control (surrounding whitespace dropped; at least 16 characters
    on a non-loopback host); None: random, shown at start (--token and $MGEMU_TOKEN win).
    Never written to a session log (:func:`to_yaml` redacts it)."""
    snapshot_hz: Annotated[float, Field(gt=0.0, le=240.0)] = 60.0
    viewer_estop: bool = True
    """Every connected client may press E-STOP, viewers too (stopping is always safe)."""
    operator_grace_s: Annotated[float, Field(ge=0.0, le=60.0)] = 2.0
    """When the operator's connection drops, a run pauses and holds after this long [s]."""
    allowed_origins: list[str] = []
    """Browser origins allowed besides the served host, e.g. 'http://lab-pc:8080' ('*': any)."""
    client_rate_hz: Annotated[float, Field(gt=0.0, le=1000.0)] = 50.0
    """Widget messages per second one client may send; the excess is dropped [1/s]."""
    unlock_backoff_s: Annotated[float, Field(gt=0.0, le=60.0)] = 1.0
    """Wait after a wrong operator token before the next try, doubling per failure [s]."""

    @field_validator("operator_token")
    @classmethod
    def _strip_token(cls, v: str | None) -> str | None:
        return (v.strip() or None) if v is not None else None
