"""The compiled cycle (app.control.kernels) against the Python reference maths, to 1e-12."""

import math
import re

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from app import config
from app.control import kernels
from app.control.admittance import AdmittanceController, AdmittanceParams
from app.control.compiled_cycle import CompiledStages
from app.control.delay_compensation import ForcePredictor, PassivityController
from app.control.emulation import EmulationController
from app.control.ik import IKResult
from app.control.joint_estimator import JointAccelerationSmoother
from app.control.safety import QD_TOLERANCE, SafetyInputs, SafetyLimits, violation
from app.control.virtual_body import VirtualStep
from app.control.wrench import PayloadModel, contact_wrench_B_W
from app.maths.rotations import quat_normalize
from app.types.rig import ArmState, DriverHealth, WrenchSample

CFG = config.load("astro_landing")
TOL = {"rtol": 1e-12, "atol": 1e-12}
SETTINGS = settings(max_examples=60, deadline=None)

seeds = st.integers(min_value=0, max_value=2**32 - 1)


def _close(a, b):
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), **TOL)


@pytest.fixture(scope="module")
def ctl():
    return EmulationController(CFG, compiled=False)


def _random_q(rng, ctl, spread=1.0):
    """Joint angles over (spread x) the joint range, limits included."""
    lo, hi = ctl.kin.q_min, ctl.kin.q_max
    return np.clip(rng.uniform(lo * spread, hi * spread), lo, hi)


def _payload(rng):
    return PayloadModel(rng.uniform(0.5, 20.0), rng.normal(0, 0.1, 3), rng.normal(0, 5.0, 6))


@SETTINGS
@given(seed=seeds)
def test_front_end_matches_fk_mount_wrench_and_jacobian(ctl, seed):
    """Stage 1 compiled: the chain's frames, the mount's poses, the compensated wrench at B
    and B's Jacobian equal the reference's to 1e-12 on random joint angles and payloads."""
    rng = np.random.default_rng(seed)
    q, raw, payload = _random_q(rng, ctl), rng.normal(0, 50.0, 6), _payload(rng)
    stages = CompiledStages(ctl.kin, ctl.mount, ctl.tracker)
    got = stages.front(q, raw, payload)
    frames = ctl.kin.chain(q)
    poses = ctl.mount.poses(frames.T_W_F)
    _close(got.frames.matrices, frames.matrices)
    _close(got.frames.joint_axes_W, frames.joint_axes_W)
    _close(got.frames.joint_origins_W, frames.joint_origins_W)
    for name in ("T_W_F", "T_W_S", "T_W_B"):
        _close(getattr(got.poses, name).R, getattr(poses, name).R)
        _close(getattr(got.poses, name).p, getattr(poses, name).p)
    _close(got.wrench_B_W, contact_wrench_B_W(raw, poses.T_W_S, poses.T_W_B, payload))
    J = ctl.kin.jacobian_from_chain(frames, poses.T_W_B.p)
    _close(got.J_B_W, J)
    _close(got.quat_W_B, poses.T_W_B.quat())


def test_front_end_keeps_nan():
    """A NaN in the raw wrench stays NaN through the compiled compensation."""
    c = EmulationController(CFG)
    raw = np.array([np.nan, 0, 0, 0, 0, 0])
    got = c._stages.front(np.deg2rad(CFG.arm.home_deg), raw, c.payload)
    assert np.isnan(got.wrench_B_W).any()


params_st = st.tuples(
    st.lists(st.floats(0.5, 50.0), min_size=6, max_size=6),
    st.lists(st.sampled_from([0.0, 1.0, 30.0, 400.0]), min_size=6, max_size=6),
    st.lists(st.sampled_from([0.0, 0.5, 5.0, 40.0]), min_size=6, max_size=6),
)


@SETTINGS
@given(
    seed=seeds,
    mkc=params_st,
    rotation=st.booleans(),
    exact=st.booleans(),
    own_kg=st.sampled_from([0.0, 0.4, 3.1]),
)
def test_admittance_step_matches_reference(seed, mkc, rotation, exact, own_kg):
    """Eq. (1)'s compiled step follows the reference step for step: pose, twist, dx and
    energy to 1e-12 over 20 steps from a random state, any m, K, C, with or without
    rotation, for both discretizations where stable, with or without the payload's own
    inertia added to the input (with_own_inertia)."""
    m, K, C = (np.array(v) for v in mkc)
    disc = "exact" if exact else "explicit"
    if not exact:
        C = np.maximum(C, 0.5)
    params = AdmittanceParams(m=m, K=K, C=C)
    rng = np.random.default_rng(seed)
    p0, quat0, twist0 = (
        rng.normal(0, 1, 3),
        quat_normalize(rng.normal(0, 1, 4)),
        rng.normal(0, 1, 6),
    )
    try:
        ref = AdmittanceController(params, 1e-3, disc, rotation)
    except Exception:  # an explicit step refused as unstable: nothing to compare
        return
    fast = AdmittanceController(params, 1e-3, disc, rotation, compiled=True)
    for a in (ref, fast):
        a.reset(p0, quat0, twist0)
    states = []
    for _ in range(20):
        q = rng.normal(0, 20.0, 6)
        states.append((ref.step(q, own_kg), fast.step(q, own_kg)))
        assert fast.energy() == pytest.approx(ref.energy(), rel=1e-12, abs=1e-12)
    for r, f in states:  # earlier states are snapshots: later steps did not change them
        for name in ("p_W", "quat_W", "v_W", "dx", "accel_W"):
            _close(getattr(f, name), getattr(r, name))
        assert f.t_steps == r.t_steps


def _virtual(rng, T_W_B):
    """A virtual body near the measured pose of B (as tracking sees it)."""
    quat = quat_normalize(T_W_B.quat() + rng.normal(0, 0.05, 4))
    return VirtualStep(
        T_W_B.p + rng.normal(0, 0.02, 3), quat, rng.normal(0, 0.3, 6), rng.normal(0, 2.0, 6),
        np.zeros(6), None,
    )  # fmt: skip


_SIGMA = re.compile(r"sigma_min=[-+0-9.e]+")


def _ik_rtol(J: np.ndarray, sigma_min: float, lam0_sq: float) -> float:
    """Relative tolerance of the IK's joint velocities: 1e-12, or the forward-error bound of
    the damped solve, 16 eps kappa, where it is larger. kappa = (|J|_F^2 + lambda_0^2) /
    (sigma_min^2 + lambda_0^2) bounds the condition number of J J^T + lambda^2 I, and a
    backward-stable solve's relative error is O(kappa eps): two correct implementations
    differ by that much near a singularity (measured over 240,000 random cases: up to
    3.6e-12 where kappa ~ 2e4; the bound keeps a 7x margin, and 1e-12 holds where the pose
    is well conditioned)."""
    kappa = (float(np.sum(J * J)) + lam0_sq) / (sigma_min * sigma_min + lam0_sq)
    return max(1e-12, 16.0 * np.finfo(float).eps * kappa)


def _same_ik(got: IKResult, ref: IKResult, J: np.ndarray, lam0_sq: float):
    """Equal to 1e-12, joint velocities normwise (a linear solve's error scales with the
    largest component, not each one) and their velocity-limit scale within
    :func:`_ik_rtol`. sigma_min is compared as sigma_min^2, the eigenvalue both compute: at
    a singular pose (joints removed at their limits) it is rounding noise, ~1e-19, and its
    square root differs (3e-10 against 0) though the solutions agree; for the same reason
    the reasons' printout of it is compared only where sigma_min^2 > 1e-12."""
    rtol = _ik_rtol(J, ref.sigma_min, lam0_sq)
    err = float(np.max(np.abs(np.asarray(got.qd) - np.asarray(ref.qd))))
    assert err <= rtol * max(1.0, float(np.max(np.abs(ref.qd)))), (err, rtol, got.qd, ref.qd)
    # the velocity scale, 1 / max_i |qd_i| / qd_max_i of the unscaled solve, carries its
    # relative error (seed 5479644: 1.4e-12 apart where rtol is 6.9e-11)
    assert got.scale == pytest.approx(ref.scale, rel=rtol, abs=1e-12)
    assert got.sigma_min**2 == pytest.approx(ref.sigma_min**2, rel=1e-12, abs=1e-12)
    assert (got.limited, got.in_workspace) == (ref.limited, ref.in_workspace)
    if ref.sigma_min**2 > 1e-12:
        assert got.reason == ref.reason
    else:
        assert _SIGMA.sub("", got.reason) == _SIGMA.sub("", ref.reason)


@SETTINGS
@given(seed=seeds, spread=st.sampled_from([0.3, 1.0, 1.2]), fast=st.booleans())
@example(seed=8647907, spread=1.2, fast=True)  # singular, scaled: 3.5e-12 apart (_ik_rtol)
@example(seed=5479644, spread=1.2, fast=False)  # scaled near a singularity: scale 1.4e-12 apart
def test_tracking_and_ik_match_reference(ctl, seed, spread, fast):
    """Stage 3 compiled: the tracking twist and the IK solution (joint velocities, scale,
    sigma_min, the reasons: limit margins, singularity, velocity and position limits)
    equal the reference's to 1e-12 (the joint velocities within the damped solve's
    conditioning where that is larger: _ik_rtol), from the middle of the range to the
    limits."""
    rng = np.random.default_rng(seed)
    q = _random_q(rng, ctl, spread)
    stages = CompiledStages(ctl.kin, ctl.mount, ctl.tracker)
    front = stages.front(q, np.zeros(6), ctl.payload)
    virtual = _virtual(rng, front.poses.T_W_B)
    if fast:  # fast enough to hit the velocity limits
        virtual = VirtualStep(virtual.p_W, virtual.quat_W, 50 * virtual.twist_W,
                              virtual.dx, virtual.accel_W, None)  # fmt: skip
    got = stages.track(q, front, virtual)
    frames = ctl.kin.chain(q)
    ref = ctl.tracker.track(q, frames, virtual, ctl.mount.poses(frames.T_W_F).T_W_B)
    _close(got.twist_cmd_W, ref.twist_cmd_W)
    _same_ik(got.ik, ref.ik, front.J_B_W, ctl.ik.lam0_sq)


def test_ik_limit_reasons_are_exercised(ctl):
    """The limited branches are compared too, not only the plain solution: with joint 2
    next to its limit, twists along every axis both ways give the reference's results,
    and some of them remove that joint."""
    q = np.deg2rad(CFG.arm.home_deg).copy()
    q[1] = ctl.kin.q_max[1] - 0.01
    stages = CompiledStages(ctl.kin, ctl.mount, ctl.tracker)
    front = stages.front(q, np.zeros(6), ctl.payload)
    T = front.poses.T_W_B
    frames = ctl.kin.chain(q)
    T_ref = ctl.mount.poses(frames.T_W_F).T_W_B
    reasons = []
    for twist in np.vstack([np.eye(6), -np.eye(6)]):
        virtual = VirtualStep(T.p.copy(), T.quat(), 0.5 * twist, np.zeros(6), np.zeros(6), None)
        got = stages.track(q, front, virtual)
        ref = ctl.tracker.track(q, frames, virtual, T_ref).ik
        _same_ik(got.ik, ref, front.J_B_W, ctl.ik.lam0_sq)
        reasons.append(got.ik.reason)
    assert any("joints 2 held at limit margin" in r for r in reasons)


def test_ik_non_finite_inputs_give_the_reference_reason(ctl):
    """A NaN joint angle zeroes the command with the reference's reason."""
    q = np.deg2rad(CFG.arm.home_deg).copy()
    q[3] = math.nan
    stages = CompiledStages(ctl.kin, ctl.mount, ctl.tracker)
    front = stages.front(q, np.zeros(6), ctl.payload)
    virtual = VirtualStep(np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(6), np.zeros(6),
                          np.zeros(6), None)  # fmt: skip
    got = stages.track(q, front, virtual)
    ref = ctl.ik.solve(q, got.twist_cmd_W, ctl.tracker.p_F_B, ctl.dt)
    assert got.ik.reason == ref.reason and got.ik.reason.startswith("non-finite input: q")
    assert not np.any(got.ik.qd)


@settings(max_examples=20, deadline=None)
@given(
    seed=seeds,
    mode=st.sampled_from(["off", "lead", "passivity", "predictor"]),
    feedforward=st.booleans(),
    inertial=st.booleans(),
)
def test_whole_controller_matches_reference(seed, mode, feedforward, inertial):
    """EmulationController compiled and reference, fed the same 40 random cycles of
    emulation (moving arm, contact wrench, any delay compensation, with or without the
    servo feed-forward and the inertial compensation, which read the compiled front end's
    Jacobian of B or the reference's), give the same outputs to 1e-12: the two pipelines
    cannot drift apart."""
    values: dict[str, object] = {
        "controller.delay_compensation.mode": mode,
        "arm.ik.servo_feedforward": feedforward,
    }
    assume(not (inertial and feedforward))  # the mass bound refuses every m for that pair
    if inertial:  # and the preset's masses with the inertial term alone
        values |= {"controller.compensation.inertial": True, "controller.m": [10, 10, 10, 1, 1, 1]}
    cfg = config.with_values(CFG, values)
    pair = [EmulationController(cfg, compiled=c) for c in (True, False)]
    rng = np.random.default_rng(seed)
    q = np.deg2rad(cfg.arm.home_deg) + rng.normal(0, 0.1, 7)
    for c in pair:
        c.safety.arm(0.0)
        c.safety.start(0.0)
        c.hold(q)
        c.prescribe(np.array([0.0, 0.0, -0.1, 0.0, 0.0, 0.0]))
        c.emulate()
    base = rng.normal(0, 5.0, 6)
    for i in range(40):
        q = q + rng.normal(0, 1e-3, 7)
        arm = ArmState(i * 1e-3, q, rng.normal(0, 0.05, 7))
        raw = base + rng.normal(0, 1.0, 6)
        outs = [
            c.update(arm, WrenchSample(i * 1e-3, raw, i), DriverHealth(), i * 1e-3) for c in pair
        ]
        a, b = outs
        for name in ("qd_cmd_rad_s", "wrench_comp_B_W", "dx", "v_W", "twist_cmd_W", "quat_W_B"):
            _close(getattr(a, name), getattr(b, name))
        _close(a.T_W_B.R, b.T_W_B.R)
        _close(a.T_W_B.p, b.T_W_B.p)
        assert a.ok == b.ok
        assert a.extra.keys() == b.extra.keys()
        for k in a.extra:
            assert a.extra[k] == pytest.approx(b.extra[k], rel=1e-10, abs=1e-12)


@SETTINGS
@given(
    seed=seeds,
    half_width=st.integers(1, 12),
    size=st.sampled_from([1, 3, 7]),
    repeat_every=st.integers(0, 4),
    drop=st.floats(0.0, 0.3),
)
def test_smoother_update_matches_reference(seed, half_width, size, repeat_every, drop):
    """The joint-acceleration smoother compiled follows the reference sample for sample:
    the same accelerations to 1e-12 of their scale (sum_j |w_j q_j|) over a random
    sequence of angles with repeated time stamps, missing samples, jittered times and a
    reset, for any half-width and sample size."""
    dt = 1e-3
    ref, fast = (JointAccelerationSmoother(dt, half_width, size, compiled=c) for c in (False, True))
    rng = np.random.default_rng(seed)
    q = rng.uniform(-2.0, 2.0, size)
    t = 0.0
    scale = np.sum(np.abs(ref.weights)) * 3.0  # |q| stays below ~3 rad
    for k in range(6 * half_width + 20):
        if k == 4 * half_width + 5:
            ref.reset()
            fast.reset()
        if not (repeat_every and k % repeat_every == 0):  # else the same state again
            t += dt * (1 + int(rng.random() < drop)) + rng.normal(0, 0.02 * dt)
            q = q + rng.normal(0, 1e-3, size)
        a, b = ref.update(q, t), fast.update(q, t)
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-12 * scale)
        np.testing.assert_array_equal(fast._state, ref._state)


def _near(draw, limit, bad):
    """A value about a symmetric limit: inside or at it; bad: beyond it or NaN."""
    sign = draw(st.sampled_from([-1.0, 1.0]))
    if bad:
        return draw(st.sampled_from([math.nan, sign * limit * 1.0001, sign * limit * 3.0]))
    return sign * limit * draw(st.sampled_from([0.0, 0.5, 0.999, 1.0]))


@st.composite
def safety_inputs(draw):
    """SafetyInputs at the astro_landing limits: every value inside or at its limit but
    for at most one (beyond it, NaN, or an array of the wrong length), the scalar checks
    (age, losses, status, acknowledgement) passing or failing."""
    lim = SafetyLimits.from_config(CFG)
    bad = draw(st.sampled_from([None, "wrench", "q", "p", "tip", "qd", "length"]))
    where = draw(st.integers(0, 6))

    def values(name, limits):
        return [_near(draw, m, bad == name and i == min(where, len(limits) - 1))
                for i, m in enumerate(limits)]  # fmt: skip

    wrench = values("wrench", lim.wrench_limit_S)
    q = values("q", lim.joint_stop_rad)
    qd = values("qd", [m * (1.0 + QD_TOLERANCE) for m in lim.qd_limits_rad_s])
    lo, hi = lim.workspace_min_W, lim.workspace_max_W
    p = [draw(st.sampled_from([lo[i], hi[i], 0.5 * (lo[i] + hi[i])])) for i in range(3)]
    if bad == "p":
        p[where % 3] = draw(st.sampled_from([lo[where % 3] - 0.01, hi[where % 3] + 0.01, math.nan]))
    if bad == "length":
        q = q[:6]
    scalar_fails = draw(st.integers(0, 3)) == 0
    return lim, SafetyInputs(
        wrench_S=np.array(wrench),
        sample_age_cycles=lim.stale_cycles if scalar_fails else draw(st.sampled_from([0, 1])),
        lost_fraction=draw(st.sampled_from([0.0, lim.max_lost_fraction])),
        sensor_status=draw(st.sampled_from([0, 0, 4])),
        arm_status=draw(st.sampled_from([0, 0, 2])),
        q_arm_rad=np.array(q),
        p_flange_W=np.array(p),
        tip_speed_cmd_m_s=abs(_near(draw, lim.max_tip_speed_m_s, bad == "tip")),
        qd_cmd_rad_s=np.array(qd),
        command_acked=draw(st.booleans()),
    )


@settings(max_examples=300, deadline=None)
@given(case=safety_inputs())
def test_safety_checks_compiled_give_the_reference_verdict(case):
    """The safety checks with the compiled array checks give the reference's verdict and
    message on inputs inside, at and beyond every limit, NaN and of the wrong length."""
    lim, x = case
    assert violation(lim, x, lim.kernel_params()) == violation(lim, x)


def test_safety_checks_compiled_pass_and_fail_where_the_reference_does():
    """The compiled array checks are exercised both ways: at the limits they hold (the
    scalar checks decide), one step beyond any of them they fail."""
    lim = SafetyLimits.from_config(CFG)
    at = SafetyInputs(np.array(lim.wrench_limit_S), 0, 0.0, 0, 0, -np.array(lim.joint_stop_rad),
                      np.array(lim.workspace_max_W), lim.max_tip_speed_m_s,
                      np.array(lim.qd_limits_rad_s), True)  # fmt: skip
    assert kernels.limits_hold(*at[:1], at.q_arm_rad, at.p_flange_W, at.tip_speed_cmd_m_s,
                               at.qd_cmd_rad_s, lim.kernel_params())  # fmt: skip
    assert violation(lim, at, lim.kernel_params()) is None
    beyond = at._replace(p_flange_W=np.array(lim.workspace_max_W) + [0, 0, 1e-9])
    assert "workspace" in violation(lim, beyond, lim.kernel_params())


@SETTINGS
@given(
    seed=seeds,
    delay=st.integers(0, 6),
    threshold=st.sampled_from([0.0, 1e-3]),
    cap=st.sampled_from([0.2, 0.5, 1.0]),
)
def test_passivity_step_matches_reference(seed, delay, threshold, cap):
    """The passivity controller compiled follows the reference step for step: the wrench
    (passed through as the same object when no surplus, damped otherwise), the damper's
    rate and dissipated energy, the observer's port energy, power and net energy, to
    1e-12, over random wrenches, twists and model energies, with a reset and a live m."""
    rng = np.random.default_rng(seed)
    m = rng.uniform(0.5, 20.0, 6)
    ref, fast = (PassivityController(1e-3, m, delay, threshold, cap, compiled=c)
                 for c in (False, True))  # fmt: skip
    damped = 0
    for k in range(60):
        if k == 30:
            for pc in (ref, fast):
                pc.reset(0.1, delay)
                pc.m = m * 1.5
        w, v = rng.normal(0, 10.0, 6), rng.normal(0, 0.2, 6)
        if k % 7 == 3:
            v[:] = 0.0  # no kinetic energy to damp
        e = rng.uniform(0.0, 0.5)  # the model holds energy it may not have been given
        a, b = ref.step(w, v, e), fast.step(w, v, e)
        assert (a is w) == (b is w)
        damped += a is not w
        _close(b, a)
        for name in ("beta_1_s", "dissipated_J"):
            assert getattr(fast, name) == pytest.approx(getattr(ref, name), rel=1e-12, abs=1e-12)
        x, y = fast.observer, ref.observer
        assert x.e_port_J == pytest.approx(y.e_port_J, rel=1e-12, abs=1e-12)
        assert x.power_W == pytest.approx(y.power_W, rel=1e-12, abs=1e-12)
        assert x.net(e) == pytest.approx(y.net(e), rel=1e-12, abs=1e-12)
    assert damped > 0


@SETTINGS
@given(
    seed=seeds,
    delay=st.integers(0, 4),
    age=st.sampled_from([None, 0, 2, 5]),
    window=st.integers(2, 6),
    body=st.sampled_from([None, 1.5, 14.6]),
    noise_cycles=st.sampled_from([1, 3, 10]),
    no_pull=st.booleans(),
)
def test_force_predictor_matches_reference(seed, delay, age, window, body, noise_cycles, no_pull):
    """The force predictor compiled follows the reference step for step: the predicted
    wrench and the stiffness estimate to 1e-12, over random sequences of wrenches (free
    flight within and just above the noise floor, contact onsets through the contact
    threshold, releases), tip velocities, positions and accelerations (or none: the
    difference of the velocity), from the window's fill-up on and after a reset."""
    rng = np.random.default_rng(seed)
    dt, floor, th = 1e-3, 0.075, 0.5
    ref, fast = (
        ForcePredictor(dt, 1.1, delay, window, th, age, body, floor, noise_cycles * dt, c, no_pull)
        for c in (False, True)
    )
    x, v, k_true = rng.normal(0.0, 0.1, 3), rng.normal(0.0, 0.05, 3), rng.uniform(0, 4e4, 3)
    weak_N = rng.choice([-1.0, 1.0], 3) * floor  # a steady weak force's direction
    contact_k = sensed_mean = 0
    for n in range(80):
        if n == 45:
            for fp in (ref, fast):
                fp.reset()
        v += rng.normal(0.0, 0.01, 3)
        x += v * dt
        phase = (n // 12) % 3  # free flight, contact, free flight near the floor
        f = rng.normal(0.0, 0.03, 6)
        if phase == 1:  # a spring along each axis, its force through the threshold
            f[:3] += -k_true * rng.uniform(0.0, 3e-5, 3) * (n % 12)
        elif phase == 2:
            f[:3] += weak_N * rng.uniform(0.5, 1.5, 3)
        a = None if age is None else rng.normal(0.0, 0.5, 3)
        pose = np.zeros((3, 4))
        pose[:, 3] = x  # B's position as a strided view, as of a pose
        target = x + rng.normal(0.0, 1e-3, 3)
        got = fast.step(f, v.tolist() if n % 5 == 0 else v, pose[:, 3], target, a)
        want = ref.step(f, v, x.copy(), target, a)
        _close(got, want)
        _close(fast.k_N_m, ref.k_N_m)
        contact_k += any(k > 0.0 for k in ref.k_N_m)
        sensed_mean += bool(np.any((np.abs(f[:3]) < floor) & (got[:3] != f[:3])))
    # The sequence drove a positive stiffness estimate: about 1 in 600 random sequences
    # regress none (the spring's random scale per step); hypothesis counts those as not
    # drawn, and fails the test (unsatisfiable) if none ever does.
    assume(contact_k > 0)
    assert sensed_mean > 0 or noise_cycles == 1  # the window's mean senses a weak force
