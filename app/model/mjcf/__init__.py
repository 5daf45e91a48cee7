r"""The MuJoCo models of the testbed and of the reference world, built from Config through
:class:`mujoco.MjSpec` (no XML text) and compiled once.

Testbed (:func:`testbed_model`): the PA10-7C from its standard DH parameters
(:mod:`.arm`), the F/T sensor at the flange (:mod:`.sensor`), the payload, ASTRO or the
probe, under the sensor (:mod:`.payload`), over a (tilted) table (:mod:`.table`), in 1 g.
Reference world (:func:`reference_model`): the same payload on a free joint in the
emulated gravity, same table. Both drive ASTRO's 18 limb joints with position servos
(:func:`.payload.add_limb_servos`; control 0 holds the rest posture). The console draws
:func:`geometry_model`: the testbed's bodies, joints and geoms without servos or sensors.

Integrators (measured): testbed ``implicitfast`` (stiff servos and limb damping, ~10 us per
step); reference ``RK4`` (~30 us per step), which keeps the free robot's linear and angular
momentum to ~1e-13 over 0.5 s where Euler/implicitfast drift by ~1e-5 relative.
Both use elliptic friction cones (``impratio`` :data:`IMPRATIO`): with pyramidal cones the
coupled edge rows stiffened the normal contact ~1.6x (measured with a direct solref).

Choices (all in the spec, none hidden):

- ``gravcomp`` on the arm links and the sensor body (the amplifier compensates the arm's own
  weight); the payload's weight is carried by the servo.
- The table: a light top on a slide joint along its normal with physical stiffness and
  damping (:mod:`app.model.surface`). The foot/top contact is stiff (standard solref,
  constant impedance d: solimp d0 = dwidth); the compliance is the joint's, so a rigid
  landing of mass m lasts :math:`\pi\sqrt{(m + m_{top})/K}` in both worlds, whatever is
  behind the foot.
- Explicit inertials everywhere (``inertiafromgeom="false"``), so the mass properties equal
  :func:`app.model.astro.payload_properties` exactly; only feet, robot body / probe collide
  with the table (contype 2 / conaffinity 1 vs the table's 1 / 1); arm geoms never collide.
- The servo gains depend on the compiled mass matrix at home: the servos are built with unit
  gains and scaled in the compiled model (:func:`.arm.set_servo_gains`), one compile in all.
- Nothing draws the reference world: it leaves out the geoms that collide with nothing and
  the light (:func:`without_drawing`; the same states to the last bit, ~5 % faster).
"""

from __future__ import annotations

import mujoco
import numpy as np

from app.config import G_EARTH, Config
from app.errors import ConfigError
from app.model import surface
from app.model.mjcf import arm, payload, sensor, table
from app.model.mjcf.arm import servo_gains, servo_natural_frequency
from app.model.mjcf.common import (
    CONTACT_SOLIMP,
    IMPRATIO,
    NEVER_COLLIDES,
    contact_of,
    new_world,
    physics_timestep,
)
from app.model.mjcf.payload import n_feet

__all__ = [
    "CONTACT_SOLIMP",
    "IMPRATIO",
    "geometry_model",
    "n_feet",
    "physics_timestep",
    "reference_model",
    "reference_spec",
    "servo_gains",
    "servo_natural_frequency",
    "testbed_model",
    "testbed_spec",
    "without_drawing",
]

REFERENCE_START_M = (0.0, 0.0, 1.0)
"""Where the reference world's B starts before the first reset [m] (any free spot)."""


def compile_spec(spec: mujoco.MjSpec, what: str) -> mujoco.MjModel:
    """Compile a spec built from the config; MuJoCo's refusal is a ConfigError (the
    config's ranges should prevent it: tests/config/test_config_fuzz.py)."""
    try:
        return spec.compile()
    except ValueError as exc:
        msg = " ".join(str(exc).split())[:300]
        raise ConfigError(f"the {what} built from this config does not compile: {msg}") from None


def testbed_spec(cfg: Config, servos: bool = True) -> mujoco.MjSpec:
    """The testbed: room, arm, sensor, payload, table top (in qpos order), then, with
    ``servos``, the unit-gain servos, the home keyframe and the F/T sensor readings."""
    spec = new_world(cfg, "mgemu_testbed", G_EARTH, mujoco.mjtIntegrator.mjINT_IMPLICITFAST)
    p = surface.surface_params(cfg)
    contact = contact_of(cfg, p)
    table.add_room(spec, cfg)
    flange = arm.add_arm(spec, cfg)
    sensor_body = sensor.add_sensor_body(flange, cfg)
    base_pose = sensor.base_pos_S(cfg), sensor.quat_S_B()
    base = payload.add_payload(sensor_body, cfg, contact, *base_pose)
    table.add_table_top(spec, cfg, p, contact)
    if servos:
        sensor.add_wrench_sensors(spec, base, cfg)
        arm.add_servos(spec, cfg)
        payload.add_limb_servos(spec, cfg)
    return spec


def testbed_model(cfg: Config) -> mujoco.MjModel:
    """The compiled testbed, servo gains set from its home inertia (one compile)."""
    model = compile_spec(testbed_spec(cfg), "testbed model")
    arm.set_servo_gains(model, cfg)
    return model


def geometry_model(cfg: Config) -> mujoco.MjModel:
    """The testbed's bodies, joints and geoms only (no servos, no sensors), for drawing it."""
    return compile_spec(testbed_spec(cfg, servos=False), "testbed geometry")


def reference_spec(
    cfg: Config, extra_mass_kg: float, extra_inertia_diag: np.ndarray, *, drawn: bool = False
) -> mujoco.MjSpec:
    """The reference world: the payload on the free joint ``astro_free`` in the emulated
    gravity over the same table.

    extra_mass_kg: Mass welded at B's origin (the emulator's virtual mass minus the robot's) [kg].
    extra_inertia_diag: (3,) its diagonal inertia, axes of B [kg m^2].
    drawn: keep what only draws (:func:`without_drawing`); nothing draws this world, a test
    compares the two.
    """
    g_m_s2 = cfg.controller.gravity.g_m_s2
    spec = new_world(cfg, "mgemu_reference", g_m_s2, mujoco.mjtIntegrator.mjINT_RK4)
    p = surface.surface_params(cfg)
    contact = contact_of(cfg, p)
    table.add_room(spec, cfg)
    level = np.array([1.0, 0.0, 0.0, 0.0])
    base = payload.add_payload(spec.worldbody, cfg, contact, np.array(REFERENCE_START_M), level)
    base.add_freejoint(name="astro_free")
    payload.add_virtual_mass(base, extra_mass_kg, extra_inertia_diag)
    table.add_table_top(spec, cfg, p, contact)
    payload.add_limb_servos(spec, cfg)
    return spec if drawn else without_drawing(spec)


def without_drawing(spec: mujoco.MjSpec) -> mujoco.MjSpec:
    """The spec without what only draws: the geoms that collide with nothing (limb links,
    mount, floor; their mass is in the bodies' explicit inertials) and the lights. Every
    forward pass places each geom and light, so the reference world's RK4 (four passes a
    step) runs ~6 % faster; its states are equal to the last bit (tests/sim/test_reference.py)."""
    for geom in [g for g in spec.geoms if (g.contype, g.conaffinity) == NEVER_COLLIDES]:
        spec.delete(geom)
    for light in list(spec.lights):
        spec.delete(light)
    return spec


def reference_model(
    cfg: Config, extra_mass_kg: float, extra_inertia_diag: np.ndarray
) -> mujoco.MjModel:
    """The compiled reference world (see :func:`reference_spec`)."""
    return compile_spec(reference_spec(cfg, extra_mass_kg, extra_inertia_diag), "reference world")
