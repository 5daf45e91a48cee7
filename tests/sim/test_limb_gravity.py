"""The testbed's limb-servo gravity feed-forward (app.sim.limb_gravity): its compiled
kernel is the numpy model's torques over k plus the targets, clipped to the joint range."""

from __future__ import annotations

import numpy as np

from app.config import Config
from app.maths.rotations import rot_x, rot_y, rot_z
from app.model.start_pose import default_start
from app.sim.limb_gravity import LimbGravityCompensation
from app.sim.testbed import SimRig

CFG = Config()


def test_compiled_controls_are_the_numpy_model():
    """On random limb angles, attitudes and targets the kernel's controls equal
    clip(u + tau / k) with tau from LimbGravity.torques (to 1e-12 rad), and a target at a
    joint limit stays there; apply() writes the same into the data's controls."""
    rig = SimRig(CFG)
    rig.reset(default_start(CFG))
    lg = rig._limb_gravity
    assert isinstance(lg, LimbGravityCompensation)
    d = rig.data
    rng = np.random.default_rng(3)
    for _ in range(50):
        d.qpos[rig.ids.limb_qpos] = rng.uniform(-1.0, 1.5, 18)
        rpy = rng.uniform(-np.pi, np.pi, 3)
        d.xmat[rig.ids.base_body] = (rot_z(rpy[2]) @ rot_y(rpy[1]) @ rot_x(rpy[0])).reshape(9)
        u = rng.uniform(lg.lo, lg.hi)
        u[0] = lg.hi[0]
        want = np.clip(u + lg.torques() * lg.inv_k, lg.lo, lg.hi)
        got = lg.controls(u).copy()
        np.testing.assert_allclose(got, want, atol=1e-12)
        lg.apply(u)  # the per-cycle path: straight into the servos' controls
        np.testing.assert_array_equal(d.ctrl[rig.ids.limb_servos], got)
        assert np.abs(lg.torques()).max() > 0.01  # a real load, not zeros
    assert got[0] <= lg.hi[0]


def test_no_compensation_when_off_or_for_the_probe():
    """Off, or a probe without limbs: no feed-forward object, the servos' controls are the
    targets' alone."""
    from app.config import with_values

    off = with_values(CFG, {"robot.limbs.gravity_compensation": False})
    assert SimRig(off)._limb_gravity is None
    probe = with_values(CFG, {"robot.payload": "probe"})
    assert SimRig(probe)._limb_gravity is None
