r"""Ground truth of the robot in a MuJoCo world (testbed or reference), for analysis only.

Two ways to one truth, sharing their maths:

- :func:`read_body_truth` (:class:`TruthReader`, bound to one world's data): the robot's
  state now, from a world's data (the session's per-cycle records, the reference world);
- :class:`TruthTape`: a world's raw state (qpos, qvel and the feet's contact forces) copied
  into preallocated rows at the end of chosen cycles, the truth of every row derived once
  after the run (:meth:`TruthTape.truth`, a :class:`~app.types.telemetry.BodyTruth` whose
  arrays have a leading axis of rows). A preview then pays a copy per cycle, not a truth.

Both run the same MuJoCo passes on the same state (:class:`_Kinematics`) and the same
numpy on their results (:func:`_body_truth`), so the tape's rows are the per-cycle truths
bit for bit (tests/sim/test_truth.py).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING, NamedTuple

import mujoco
import numpy as np

from app.types.telemetry import BodyTruth

if TYPE_CHECKING:
    from app.sim.reference import RobotIds

_XBODY = mujoco.mjtObj.mjOBJ_XBODY
_QPOS_QVEL = int(mujoco.mjtState.mjSTATE_QPOS | mujoco.mjtState.mjSTATE_QVEL)
"""MuJoCo's state signature of qpos then qvel."""


def foot_forces_W(
    model: mujoco.MjModel, data: mujoco.MjData, ids: RobotIds, out: np.ndarray | None = None
) -> np.ndarray:
    """Table contact force ON each foot, in W [N] -> (n_feet, 3) (from the last step),
    into out when given."""
    if out is None:
        out = np.zeros((len(ids.foot_geoms), 3))
    else:
        out[:] = 0.0
    if data.ncon == 0:
        return out
    con = data.contact
    geom, frame, efc = con.geom, con.frame, con.efc_address
    table = ids.table_geom
    f6 = np.zeros(6)
    for c in np.flatnonzero(((geom[:, 0] == table) | (geom[:, 1] == table)) & (efc >= 0)):
        g1, g2 = int(geom[c, 0]), int(geom[c, 1])
        foot = g2 if g1 == table else g1
        hit = np.flatnonzero(ids.foot_geoms == foot)
        if hit.size == 0:
            continue
        mujoco.mj_contactForce(model, data, int(c), f6)
        f_on_geom2_W = frame[c].reshape(3, 3).T @ f6[:3]  # frame rows: normal, t1, t2
        out[hit[0]] += f_on_geom2_W if foot == g2 else -f_on_geom2_W
    return out


class _Kinematics:
    """MuJoCo's kinematics, com and subtree velocities at a data's qpos/qvel (cheap; mj_step
    refreshes them anyway), read out for the robot's base B (data's rows bound once)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, ids: RobotIds) -> None:
        self.model, self.data, self.base = model, data, ids.base_body
        b = ids.base_body
        self._rows = (data.xpos[b], data.xquat[b], data.subtree_com[b], data.subtree_linvel[b])

    def into(
        self,
        p_B_W: np.ndarray,
        quat_W_B: np.ndarray,
        vel6: np.ndarray,
        com_W: np.ndarray,
        vcom_W: np.ndarray,
    ) -> None:
        """B's position (3,) [m], attitude (4,), velocity (6,) (angular, linear of B's
        origin; W) [rad/s, m/s] and its subtree's com and com velocity (3,) [m, m/s] at
        the data's state, into the arrays given."""
        self._passes(vel6)
        xpos, xquat, com, vcom = self._rows
        p_B_W[:] = xpos
        quat_W_B[:] = xquat
        com_W[:] = com
        vcom_W[:] = vcom

    def _passes(self, vel6: np.ndarray) -> None:
        """MuJoCo's passes at the data's state; B's velocity into vel6 (6,)."""
        m, d = self.model, self.data
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_comVel(m, d)
        mujoco.mj_subtreeVel(m, d)
        mujoco.mj_objectVelocity(m, d, _XBODY, self.base, vel6, 0)

    def rows_into(self, qpos: np.ndarray, qvel: np.ndarray, r: _Readout) -> None:
        """:meth:`into` at each state (qpos (n, nq), qvel (n, nv)), into r's rows (n, k)
        (one loop with everything bound: ~5 us a row, MuJoCo's passes)."""
        dq, dv, passes = self.data.qpos, self.data.qvel, self._passes
        xpos, xquat, com, vcom = self._rows
        p_B_W, quat_W_B, vel6, com_W, vcom_W = r
        for i in range(len(qpos)):
            dq[:] = qpos[i]
            dv[:] = qvel[i]
            passes(vel6[i])
            p_B_W[i] = xpos
            quat_W_B[i] = xquat
            com_W[i] = com
            vcom_W[i] = vcom


class _Readout(NamedTuple):
    """:meth:`_Kinematics.into`'s read-outs, (..., k) arrays."""

    p_B_W: np.ndarray
    quat_W_B: np.ndarray
    vel6: np.ndarray
    com_W: np.ndarray
    vcom_W: np.ndarray

    @staticmethod
    def empty(*lead: int) -> _Readout:
        """Uninitialized read-outs with leading axes lead."""
        return _Readout(*(np.empty((*lead, k)) for k in (3, 4, 6, 3, 3)))


def _body_truth(
    model: mujoco.MjModel,
    ids: RobotIds,
    r: _Readout,
    q_limbs_rad: np.ndarray,
    foot_force_W: np.ndarray,
) -> BodyTruth:
    """The truth of :meth:`_Kinematics.into`'s read-outs (..., k), any leading axes.

    The com is the real robot's: the reference world's extra point mass at B is taken out
    (or, when it was taken off the base, put back), so ``emulated_com_velocity`` applies
    to the testbed and the reference alike."""
    m_e, com_W, vcom_W, vel6 = ids.extra_mass_kg, r.com_W, r.vcom_W, r.vel6
    if m_e != 0.0:
        mass = model.body_subtreemass[ids.base_body]
        com_W = (mass * com_W - m_e * r.p_B_W) / (mass - m_e)
        vcom_W = (mass * vcom_W - m_e * vel6[..., 3:]) / (mass - m_e)
    return BodyTruth(
        p_B_W=r.p_B_W,
        quat_W_B=r.quat_W_B,
        twist_B_W=np.concatenate([vel6[..., 3:], vel6[..., :3]], axis=-1),
        q_limbs_rad=q_limbs_rad,
        foot_force_W=foot_force_W,
        com_W=com_W,
        vcom_W=vcom_W,
    )


class TruthReader:
    """:func:`read_body_truth` bound to one world's data: its rows looked up once, so a
    world read every cycle (the testbed, the reference world) pays ~3 µs less a read;
    the same passes and numpy, the same bits."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, ids: RobotIds) -> None:
        self.model, self.data, self.ids = model, data, ids
        self._kinematics = _Kinematics(model, data, ids)
        self._qpos = data.qpos
        self._limb_qpos = ids.limb_qpos

    def read(self) -> BodyTruth:
        """Ground truth of the robot at the current qpos/qvel (contact forces: last step)."""
        r = _Readout(np.empty(3), np.empty(4), np.empty(6), np.empty(3), np.empty(3))
        self._kinematics.into(*r)
        feet = foot_forces_W(self.model, self.data, self.ids)
        return _body_truth(self.model, self.ids, r, self._qpos[self._limb_qpos], feet)


def read_body_truth(model: mujoco.MjModel, data: mujoco.MjData, ids: RobotIds) -> BodyTruth:
    """Ground truth of the robot at the current qpos/qvel (contact forces: last step)."""
    return TruthReader(model, data, ids).read()


def stack_truths(truths: Sequence[BodyTruth]) -> BodyTruth:
    """Per-cycle truths as one BodyTruth of (n, ...) arrays, the form of
    :meth:`TruthTape.truth`."""
    fields = dataclasses.fields(BodyTruth)
    return BodyTruth(**{f.name: np.array([getattr(t, f.name) for t in truths]) for f in fields})


class TruthTape:
    """A world's raw state at the end of chosen cycles, in preallocated rows; the ground
    truth of every row derived after the run (module docstring)."""

    def __init__(self, model: mujoco.MjModel, ids: RobotIds, rows: int) -> None:
        """rows: how many states it can keep (record() refuses more)."""
        self.model, self.ids = model, ids
        self._state = np.zeros((rows, mujoco.mj_stateSize(model, _QPOS_QVEL)))
        """(rows, nq + nv) each recorded state as MuJoCo packs it (one copy a row)."""
        self.qpos = self._state[:, : model.nq]
        """(rows, nq) joint positions of each recorded state."""
        self.qvel = self._state[:, model.nq :]
        """(rows, nv) joint velocities of each recorded state."""
        self.foot_force_W = np.zeros((rows, len(ids.foot_geoms), 3))
        """(rows, n_feet, 3) contact force on each foot from the table, in W [N]."""
        self.n = 0
        """Rows recorded so far."""

    def record(self, data: mujoco.MjData) -> None:
        """Copy data's state (and its last step's foot forces) into the next row."""
        i = self.n
        if i == len(self.qpos):
            raise IndexError(f"TruthTape: all {i} rows are recorded")
        mujoco.mj_getState(self.model, data, self._state[i], _QPOS_QVEL)
        if data.ncon:
            foot_forces_W(self.model, data, self.ids, self.foot_force_W[i])
        self.n = i + 1

    def truth(self) -> BodyTruth:
        """The ground truth of every recorded row: a BodyTruth of (n, ...) arrays, each row
        what :func:`read_body_truth` gives at that state."""
        m, n, ids = self.model, self.n, self.ids
        r = _Readout.empty(n)
        _Kinematics(m, mujoco.MjData(m), ids).rows_into(self.qpos[:n], self.qvel[:n], r)
        return _body_truth(m, ids, r, self.qpos[:n, ids.limb_qpos], self.foot_force_W[:n])
