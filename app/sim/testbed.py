"""The simulated testbed rig: PA10-7C + F/T sensor + payload over the table, in MuJoCo.

:class:`SimRig` implements :class:`app.types.rig.Rig`. The controller only sees
:class:`SimArm` (encoder angles and the servo interface's velocities, velocity commands
after ``controller.command_latency_s`` and the drive's lag, :mod:`app.sim.arm_interface`)
and :class:`SimSensor` (the ATI-convention wrench through
:class:`~app.sim.sensor_model.SensorModel`). Ground truth is for logging only.

Timing: ``advance`` runs ``physics_substeps`` physics steps per control cycle, then
samples the sensor. MuJoCo's force/torque sensors (and contact forces) are evaluated in the
forward pass of each step, at its start; the sensor reads their mean over the cycle's steps
(as a real sensor's anti-aliasing filter averages what happens between two samples),
centred :math:`(n_{sub} + 1)/2` physics steps before the returned time; this adds to
``sensor.delay_s``. The mean matters: the limb servos' targets change once per control
cycle, so their torques (and the limbs' reaction on the sensor) step every cycle and relax
within it. One step's reading alone sees them at one phase, a bias proportional to the limbs'
speed: during a 0.4 s crouch it was a 0.05 N s impulse no momentum change accounts for, and
the emulated base left the crouch 3 mm/s off the free-floating base. The mean times the
cycle is the impulse the physics steps delivered, so eq. (1) integrates the momentum the
limbs really exchanged with the base (tests/experiments/test_limb_momentum.py).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numba import njit

from app.config import Config
from app.control.ik import DifferentialIK
from app.errors import ConfigError, ControllerError, EmulatorError
from app.maths.se3 import SE3
from app.model import mjcf
from app.model.start_pose import default_start
from app.sim.arm_interface import ArmInterface
from app.sim.limb_gravity import LimbGravityCompensation
from app.sim.reference import RobotIds, apply_wrench_at_origin
from app.sim.sensor_model import STATUS_AXIS_SHIFT, STATUS_SATURATED, SensorModel
from app.sim.truth import TruthReader
from app.types.rig import ArmState, DriverHealth, RigTruth, WrenchSample

LEVEL_QUAT = np.array([1.0, 0.0, 0.0, 0.0])
START_POSE_TOL = 1e-12
"""Residual [m, rad] the start-pose IK converges to (the model's kinematics are exact)."""


_DIVERGENCE_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
)
"""MuJoCo warnings after which it has reset the state: the run cannot go on."""


_HEALTHY = DriverHealth.healthy()
"""What the simulated links report every cycle (frozen: one instance serves them all)."""


@njit(cache=True)
def _scaled_sum(rows: np.ndarray, scale: float, out: np.ndarray) -> None:  # pragma: no cover
    """out = scale * (sum of rows (k, n), first to last) (n,) (compiled: a cycle's mean of
    its physics steps' F/T readings)."""
    for i in range(rows.shape[1]):
        acc = 0.0
        for k in range(rows.shape[0]):
            acc += rows[k, i]
        out[i] = acc * scale


def _span(idx: np.ndarray, what: str) -> slice:
    """The slice of consecutive indices idx (each group lies in order in the model, so the
    rig reads and writes MuJoCo's arrays through views)."""
    lo = int(idx[0])
    if not np.array_equal(idx, np.arange(lo, lo + len(idx))):
        raise EmulatorError(f"{what}: the model's indices {idx.tolist()} are not consecutive")
    return slice(lo, lo + len(idx))


class SimArm:
    """Arm servo interface of the simulated PA10: encoders out, lagged commands in
    (:class:`~app.sim.arm_interface.ArmInterface`)."""

    def __init__(self, rig: SimRig) -> None:
        self._rig = rig
        self.interface = ArmInterface(rig.cfg, rig.dt)
        self.latency_cycles = self.interface.command_path.latency_cycles
        self.latest = np.zeros(7)
        self._t_s = 0.0
        self.clear()

    def clear(self) -> None:
        """Zero the latest command and the command path."""
        self.latest = np.zeros(7)
        self.interface.command_path.clear()

    def sample(self, t_s: float, reset: bool = False) -> None:
        """Read the encoders once this cycle, at the rig's time t_s [s] (reset: start them
        at rest)."""
        r = self._rig
        enc = self.interface.encoders
        if reset:
            enc.reset(r.q_arm_rad)
        else:
            enc.sample(r.q_arm_rad, r.qd_arm_rad_s)
        self._t_s = t_s

    def read(self) -> ArmState:
        """Encoder angles [rad] and the interface's velocities [rad/s] of this cycle."""
        enc = self.interface.encoders
        return ArmState(self._t_s, enc.q_rad.copy(), enc.qd_rad_s.copy(), self._rig.cycle)

    def command(self, qd_rad_s: np.ndarray) -> None:
        """Joint velocity command [rad/s] (7,); reaches the servo latency_cycles later."""
        qd = np.array(qd_rad_s, dtype=float).reshape(7)
        if not all(map(math.isfinite, qd.tolist())):
            raise EmulatorError(f"arm command must be finite, got {qd}")
        self.latest = qd

    def stop(self) -> None:
        """Zero the command at the servo now (bypasses the latency)."""
        self.clear()
        self._rig.set_servo(np.zeros(7))

    def brake(self) -> None:
        """The simulated PA10 has no brake model: it holds with zero velocity, as stop()."""
        self.stop()

    def release_blocker(self) -> str | None:
        """Nothing in simulation keeps the brakes on."""
        return None

    def next_applied(self) -> np.ndarray:
        """Advance the command path by one control cycle; the servo's setpoint now (a view,
        valid until the next call)."""
        return self.interface.command_path.step(self.latest)


class SimSensor:
    """The F/T sensor: wrench the payload applies to the tool side, about ft_site, in S."""

    def __init__(self, rig: SimRig, true_wrench_S: np.ndarray) -> None:
        """true_wrench_S: the rig's true wrench (6,) [N, N m], updated in place each cycle."""
        self._rig = rig
        self._true_S = true_wrench_S
        self.sample: WrenchSample | None = None
        self.reset()

    def reset(self) -> None:
        cfg = self._rig.cfg.sensor
        self.model = SensorModel(cfg, self._rig.dt)
        self.accel_model = (
            SensorModel.accelerometer(cfg, self._rig.dt) if cfg.accelerometer.enabled else None
        )
        """The accelerometer's electronics, sampled with the wrench (None: there is none)."""
        self.sample, self._seq = None, 0

    def acquire(self, t_s: float) -> None:
        """Take one sample of the current true wrench (and acceleration) through the sensor
        model, at the rig's time t_s [s]."""
        wrench_S, status = self.model.measure(self._true_S)
        accel_S = None
        if self.accel_model is not None:
            accel_S, accel_status = self.accel_model.measure(self._rig.true_accel_S)
            if accel_status:  # saturated: the device's status word says so, bits 14-16
                status |= STATUS_SATURATED | (accel_status >> STATUS_AXIS_SHIFT) << (
                    STATUS_AXIS_SHIFT + 6
                )
        self.sample = WrenchSample(t_s, wrench_S, self._seq, status, accel_S)
        self._seq += 1

    def read(self) -> WrenchSample | None:
        """Latest sample, None before the first."""
        return self.sample

    def tare(self) -> None:
        """No-op: the controller tares in software."""


class SimRig:
    """Simulated testbed implementing the Rig protocol (plus reset, truth, external pushes)."""

    simulated = True

    def __init__(self, cfg: Config) -> None:
        self.cfg = cfg
        self.dt = cfg.loop.dt
        self.substeps = cfg.loop.physics_substeps
        self.model = mjcf.testbed_model(cfg)
        self.data = mujoco.MjData(self.model)
        d = self.data
        self._ctrl = d.ctrl
        """MuJoCo's arrays are read and written in place, through views (they live as long as
        data)."""
        self._warnings = tuple(d.warning[w] for w in _DIVERGENCE_WARNINGS)
        """MuJoCo's counters of the warnings after which it reset the state (live views)."""
        m = self.model
        joints = [m.joint(f"arm_j{j + 1}").id for j in range(7)]
        self.arm_qpos = np.array([m.jnt_qposadr[j] for j in joints])
        self.arm_dofs = np.array([m.jnt_dofadr[j] for j in joints])
        self.q_arm_rad = d.qpos[_span(self.arm_qpos, "arm joint angles")]
        self.qd_arm_rad_s = d.qvel[_span(self.arm_dofs, "arm joint velocities")]
        """(7,) the arm's true joint angles [rad] and velocities [rad/s] (views of data)."""
        self.ids = RobotIds.of(m, cfg)
        self._limb_gravity = LimbGravityCompensation.of(m, d, self.ids, cfg)
        """The limb servos' gravity feed-forward (app.sim.limb_gravity; None: off)."""
        self._limb_u = np.zeros(self.ids.limb_servos.size)
        """The limb servos' controls for their targets (offsets from the rest posture)."""
        act_ids = [m.actuator(f"arm_servo_p{j + 1}").id for j in range(7)]
        self._act_adr = np.array([m.actuator_actadr[a] for a in act_ids])
        self._kp = np.array([m.actuator_gainprm[a, 0] for a in act_ids])
        self._ctrl_v = np.array([m.actuator(f"arm_servo_v{j + 1}").id for j in range(7)])
        self._ctrl_p = np.array(act_ids)
        self._servo_v = d.ctrl[_span(self._ctrl_v, "arm velocity servos")]
        self._servo_p = d.ctrl[_span(self._ctrl_p, "arm position servos")]
        """Views of the controls of both halves of the arm's PI servos."""
        f_adr, t_adr = m.sensor("ft_force").adr[0], m.sensor("ft_torque").adr[0]
        self._sens_idx = np.r_[f_adr : f_adr + 3, t_adr : t_adr + 3]
        self._ft = d.sensordata[_span(self._sens_idx, "F/T sensor")]
        """(6,) view of the F/T sensor's force and torque of the last step (MuJoCo's sign)."""
        self._ft_steps = np.zeros((self.substeps, 6))
        """The F/T readings of each physics step of a control cycle."""
        self._mean_sign = -1.0 / self.substeps
        """Their mean, sign flipped (true_wrench_S)."""
        self.true_accel_S = np.zeros(3)
        """The accelerometer's true reading (``sensor.accelerometer``: at B, S's axes, with
        the wrench's sample): B's mean acceleration over the last control cycle minus
        gravity [m/s^2] (zeros without one)."""
        self._accelerometer = cfg.sensor.accelerometer.enabled
        self._site_S = m.site("ft_site").id
        self._g_W = np.array(m.opt.gravity)
        self._v_B_W = np.zeros(3)
        """B's linear velocity at the end of the last cycle, in W [m/s]."""
        self._vel6 = np.zeros(6)
        _scaled_sum(self._ft_steps, 1.0, np.zeros(6))  # compiled (or loaded) before a cycle
        self._base = self.ids.base_body
        self._truth = TruthReader(m, d, self.ids)
        self._ik = DifferentialIK.from_config(cfg.arm)
        self._T_F_base = self._flange_to_base()
        self._wrench_ext_W = np.zeros(6)
        self._wrench_S = np.zeros(6)
        """The sensor's true wrench: its mean over the last control cycle (ATI, in S)."""
        self._push = False
        """An external push is on (apply_external_wrench_W)."""
        self.cycle = 0
        self.arm = SimArm(self)
        self.sensor = SimSensor(self, self._wrench_S)
        self._started = False
        self._bad_qacc = 0
        self.truth_reads = 0
        """Calls of truth() so far (each costs a kinematics pass and the contact forces)."""

    # ------------------------------------------------------------------ Rig protocol
    def start(self) -> None:
        """Build the world at the default start pose (unless reset() was called)."""
        if not self._started:
            self.reset(default_start(self.cfg))

    def advance(self, dt_s: float) -> float:
        """Run dt_s of simulation (whole control cycles); sample the sensor each cycle.

        The limb servos' gravity feed-forward (the base's attitude) and a push (B's origin
        and com) read MuJoCo's kinematics of the state the cycle starts from (mj_step
        leaves them at the state its last step started from), so what the cycle applies
        does not depend on whether the ground truth (which refreshes them too) was read in
        between. The feed-forward gets them from the cycle's first physics step itself,
        run as mj_step1 (positions and velocities: mj_step's first passes), the controls,
        then mj_step2; a push from a kinematics pass before it."""
        n = 1 if dt_s == self.dt else self._cycles_in(dt_s)
        m, d, arm, sensor = self.model, self.data, self.arm, self.sensor
        push, ft, steps = self._push, self._ft, self._ft_steps
        limb_gravity, substeps = self._limb_gravity, range(1, self.substeps)
        for _ in range(n):
            self.set_servo(arm.next_applied())
            if push:  # the kinematics of the state now (after mj_step: of the step's start)
                mujoco.mj_kinematics(m, d)
                self._apply_external()
            if limb_gravity is not None:
                mujoco.mj_step1(m, d)
                limb_gravity.apply(self._limb_u)
                mujoco.mj_step2(m, d)
            else:
                mujoco.mj_step(m, d)
            steps[0] = ft
            for k in substeps:
                if push:
                    self._apply_external()
                mujoco.mj_step(m, d)
                steps[k] = ft
            _scaled_sum(steps, self._mean_sign, self._wrench_S)
            if self._accelerometer:
                self._accelerate()
            self.cycle += 1
            t_s = float(d.time)
            arm.sample(t_s)
            sensor.acquire(t_s)
        a, b, c = self._warnings
        bad = a.number + b.number + c.number
        if bad != self._bad_qacc:
            self._bad_qacc = bad
            raise EmulatorError(
                f"the simulated testbed diverged at t = {d.time:.4f} s (NaN or huge "
                "acceleration; MuJoCo reset its state): the run stops here. Check contact "
                "stiffness, servo bandwidth and physics_substeps."
            )
        return float(d.time)

    def _base_velocity_W(self) -> np.ndarray:
        """(3,) B's linear velocity now, in W [m/s] (a kinematics pass of the state now:
        mj_step leaves MuJoCo's at its last step's start)."""
        m, d = self.model, self.data
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_comVel(m, d)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_XBODY, self._base, self._vel6, 0)
        return self._vel6[3:].copy()

    def _accelerate(self) -> None:
        """The accelerometer's true reading of the cycle just run: B's mean acceleration
        over it (its velocity's change over dt: what an anti-aliased accelerometer sample
        holds) minus gravity, in S's axes [m/s^2]."""
        v = self._base_velocity_W()
        a_W = (v - self._v_B_W) / self.dt
        self._v_B_W = v
        R_W_S = self.data.site_xmat[self._site_S].reshape(3, 3)
        self.true_accel_S[:] = R_W_S.T @ (a_W - self._g_W)

    def _cycles_in(self, dt_s: float) -> int:
        """The whole control cycles dt_s [s] spans (EmulatorError when it is not whole)."""
        n = int(round(dt_s / self.dt))
        if n < 1 or abs(n * self.dt - dt_s) > 1e-9:
            raise EmulatorError(
                f"advance({dt_s}): must be a multiple of the control period {self.dt}"
            )
        return n

    def truth(self) -> RigTruth:
        """Ground truth of the payload, the arm's true joint angles and the feet (computed
        on each call: the session asks only when it logs, keeps or shows it)."""
        self.truth_reads += 1
        return RigTruth(
            robot=self._truth.read(),
            q_arm_rad=self.q_arm_rad.copy(),
            p_feet_W=self.data.geom_xpos[self.ids.foot_geoms].copy(),
        )

    def health(self) -> DriverHealth:
        """The simulated links never lose a record."""
        return _HEALTHY

    def close(self) -> None:
        """Stop the arm."""
        self.arm.stop()

    # ------------------------------------------------------------------ plant access
    def set_servo(self, qd_rad_s: np.ndarray) -> None:
        """Velocity setpoint of both halves of each joint's PI servo [rad/s]."""
        self._servo_v[:] = qd_rad_s
        self._servo_p[:] = qd_rad_s

    def true_wrench_S(self) -> np.ndarray:
        """Wrench the payload applies to the sensor, about ft_site, in S (ATI) [N, N m]:
        its mean over the physics steps of the last control cycle (module docstring).

        MuJoCo's force/torque sensors give the parent's action on the child (the sensor on
        the payload), so the sign is flipped (pinned by tests/sim/test_testbed.py).
        """
        return self._wrench_S.copy()

    def apply_external_wrench_W(self, wrench_W: np.ndarray) -> bool:
        """External push (force [N], torque [N m]) at B's origin, in W, until changed."""
        self._wrench_ext_W = np.asarray(wrench_W, dtype=float).reshape(6).copy()
        self._push = bool(self._wrench_ext_W.any())
        if not self._push:
            self.data.xfrc_applied[self._base] = 0.0
        return True

    def set_limb_targets(self, q_rad: np.ndarray) -> bool:
        """ASTRO's limb servo targets (3 n_limbs,) [rad], held until changed (False: the
        probe has no limbs); the gravity feed-forward is added every cycle."""
        if self.ids.limb_servos.size == 0:
            return False
        self._limb_u = self.ids.limb_controls(self.model, q_rad)
        self._apply_limb_controls()
        return True

    def _apply_limb_controls(self) -> None:
        """The limb servos' controls now: the targets' plus the gravity feed-forward."""
        lg, servos = self._limb_gravity, self.ids.limb_servos
        u = self._limb_u if lg is None else lg.controls(self._limb_u)
        self._ctrl[servos] = u

    def _apply_external(self) -> None:
        apply_wrench_at_origin(self.data, self._base, self._wrench_ext_W)

    # ------------------------------------------------------------------ set-up
    def reset(self, p_B_W_start: np.ndarray, quat_W_B: np.ndarray = LEVEL_QUAT) -> None:
        """Rebuild the state: arm placed so B is at the pose [m, (w,x,y,z)], limbs resting
        in 1 g, the servos in static equilibrium, everything still, time 0."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self._bad_qacc = 0
        d.qpos[self.arm_qpos] = self._start_angles(SE3.from_quat(quat_W_B, p_B_W_start))
        self._settle_limbs()
        self._preload_servo()
        np.negative(self._ft, out=self._wrench_S)  # still: every step reads this
        if self._accelerometer:  # still too: the reading is -g, in S
            self._v_B_W = self._base_velocity_W()
            R_W_S = d.site_xmat[self._site_S].reshape(3, 3)
            self.true_accel_S[:] = -(R_W_S.T @ self._g_W)
        self._wrench_ext_W = np.zeros(6)
        self._push = False
        self.arm.clear()
        self.set_servo(np.zeros(7))
        self.cycle = 0
        self.arm.sample(float(d.time), reset=True)
        self.sensor.reset()
        self.sensor.acquire(float(d.time))
        self._started = True

    def _flange_to_base(self) -> SE3:
        """Pose of the model's robot base body on the flange (from the compiled model)."""
        m, d = self.model, self.data
        q = np.radians(self.cfg.arm.home_deg)
        d.qpos[self.arm_qpos] = q
        mujoco.mj_kinematics(m, d)
        T_W_base = SE3(d.xmat[self._base].reshape(3, 3).copy(), d.xpos[self._base].copy())
        return self._ik.kin.fk(q).inverse() @ T_W_base

    def _start_angles(self, T_W_B: SE3) -> np.ndarray:
        """Arm angles putting B at T_W_B (position IK from arm.home_deg)."""
        try:
            q0 = np.radians(self.cfg.arm.home_deg)
            return self._ik.position_ik(q0, T_W_B, self._T_F_base, tol=START_POSE_TOL)
        except ControllerError as exc:
            raise ConfigError(
                f"start pose of B p={np.round(T_W_B.p, 4).tolist()} is out of the arm's reach "
                f"({exc}); lower experiment.start_height_m or move surface.center_m towards "
                "the arm"
            ) from exc

    def _settle_limbs(self) -> None:
        """Limb joints at their servos' static equilibrium under 1 g, targets at the rest
        posture q_ref: q = q_ref + (tau(q) - g(q)) / k (servo stiffness k, the gravity
        feed-forward tau, zero when off: q = q_ref - g(q) / k)."""
        m, d = self.model, self.data
        dofs, qadr, servos = self.ids.limb_dofs, self.ids.limb_qpos, self.ids.limb_servos
        self._limb_u = np.zeros(servos.size)
        if dofs.size == 0:
            return
        d.ctrl[servos] = 0.0
        k = m.actuator_gainprm[servos, 0]
        stiff = k > 0
        k_safe = np.where(stiff, k, 1.0)
        q_ref = m.actuator_biasprm[servos, 0] / k_safe
        lg = self._limb_gravity
        for _ in range(30):
            mujoco.mj_forward(m, d)
            tau = -d.qfrc_bias[dofs] + (lg.torques() if lg is not None else 0.0)
            q_new = q_ref + tau / k_safe
            d.qpos[qadr[stiff]] = q_new[stiff]
        mujoco.mj_forward(m, d)
        self._apply_limb_controls()

    def _preload_servo(self) -> None:
        """Integrated setpoints offset by tau / kp so the servos hold the payload still."""
        m, d = self.model, self.data
        d.act[self._act_adr] = d.qpos[self.arm_qpos]
        mujoco.mj_forward(m, d)
        tau = d.qfrc_bias[self.arm_dofs] - d.qfrc_passive[self.arm_dofs]
        d.act[self._act_adr] = d.qpos[self.arm_qpos] + tau / self._kp
        mujoco.mj_forward(m, d)
