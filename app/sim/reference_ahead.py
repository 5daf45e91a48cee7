r"""The reference world rolled out ahead of a headless run, on a worker thread.

The reference world's input is its start (the testbed robot's pose when the emulation
starts, the schedule's launch twist) and the schedule's push; nothing of the emulation
after that. So a free-running run need not step it inside its loop: from the start, a
worker thread rolls it out cycle by cycle, ``loop.physics_substeps`` physics steps a
cycle as :meth:`~app.sim.reference.ReferenceWorld.step`, the same states to the last bit,
and reads each cycle's truth; the loop takes them in order (:meth:`ReferenceAhead.next`).

- Clear of the table, chunks are rolled by ``mujoco.rollout`` (MuJoCo's C loop, which
  releases the GIL: on the second core, beside the loop) on a copy of the world's model
  with distance sensors to the table (the same dynamics:
  tests/sim/test_reference_ahead.py). A chunk is kept up to the first cycle with a
  physics step that starts or ends less than
  :data:`~app.sim.cycle_rollout.CLEAR_GAP_M` from the table: no contact can be in the
  cycles kept, so their foot forces are zero, and their truths are derived from their
  states as :class:`~app.sim.truth.TruthTape` does (the per-cycle truth, bit for bit), by
  the loop as it takes the run's first cycle (derived in the worker, they held the GIL
  that the loop lets go of in each numpy call: it waited ~0.2-0.4 s a run for it).
- Near the table the worker steps the model itself and reads each cycle's truth after
  its steps, as the loop did (the contact forces are those of MuJoCo's last RK4 stage,
  which rollout does not hand out), until the robot is
  :data:`~app.sim.cycle_rollout.RETURN_GAP_M` clear again.

The worker stays at most :data:`AHEAD_CYCLES` ahead of the loop; a push (a pulse in the
schedule) is applied per physics step at the body's pose, so a run with one steps its
reference world in the loop as before.
"""

from __future__ import annotations

import dataclasses
import threading
from collections import deque

import mujoco
import numpy as np
from mujoco import rollout

from app.errors import EmulatorError
from app.sim.cycle_rollout import CLEAR_GAP_M, RETURN_GAP_M, add_gap_sensors
from app.sim.reference import ReferenceWorld
from app.sim.truth import TruthReader, TruthTape
from app.types.telemetry import BodyTruth

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS
CHUNK_CYCLES = 100
"""Control cycles rolled out per mujoco.rollout call."""
AHEAD_CYCLES = 1000
"""How far the worker may run ahead of the loop [cycles]."""


def gap_model(world: ReferenceWorld) -> mujoco.MjModel:
    """The world's model with distance sensors to the table after its own sensors
    (:func:`~app.sim.cycle_rollout.add_gap_sensors`)."""
    spec = world.spec()
    m = world.model
    add_gap_sensors(spec, m)
    gm = spec.compile()
    same = (
        gm.nsensordata > m.nsensordata
        and gm.opt.timestep == m.opt.timestep
        and gm.opt.integrator == m.opt.integrator
        and (gm.nq, gm.nv, gm.nu, gm.ngeom) == (m.nq, m.nv, m.nu, m.ngeom)
        and mujoco.mj_stateSize(gm, STATE_SPEC) == mujoco.mj_stateSize(m, STATE_SPEC)
    )
    if not same:
        raise EmulatorError("reference ahead: the gap model's state differs from the world's")
    return gm


class ReferenceAhead:
    """The truths of a reference world after each of its next control cycles, rolled out
    on a worker thread from the world's state now (module docstring)."""

    def __init__(self, world: ReferenceWorld, dt_s: float) -> None:
        """dt_s: control period [s] (a whole number of the world's physics steps)."""
        sub = int(round(dt_s / world.model.opt.timestep))
        if sub < 1 or abs(sub * world.model.opt.timestep - dt_s) > 1e-9:
            raise EmulatorError(f"reference ahead: {dt_s} s is not whole physics steps")
        self.substeps = sub
        self.model = gap_model(world)
        self.ids = world.ids
        self._n_world = world.model.nsensordata
        self._data = mujoco.MjData(self.model)
        self._state = np.empty(mujoco.mj_stateSize(self.model, STATE_SPEC))
        mujoco.mj_getState(world.model, world.data, self._state, STATE_SPEC)
        self._data.ctrl[:] = world.data.ctrl
        self._data.qacc_warmstart[:] = world.data.qacc_warmstart
        self._ctrl = np.repeat(world.data.ctrl[None], CHUNK_CYCLES * sub, axis=0)[None]
        self._qpos = slice(1, 1 + self.model.nq)  # FULLPHYSICS: time, qpos, qvel, ...
        self._qvel = slice(1 + self.model.nq, 1 + self.model.nq + self.model.nv)
        self.rolled = 0
        """Cycles rolled out by mujoco.rollout so far."""
        self.stepped = 0
        """Cycles stepped one by one (near the table) so far."""
        self._scratch = mujoco.MjData(self.model)
        """The worker's data for gaps (its stepping data keeps its warm start)."""
        self._ready: deque[list[BodyTruth] | np.ndarray] = deque()
        """Runs of cycles handed out: truths (stepped), or end states (rolled; the loop
        derives their truths, so that the worker's Python holds the GIL little)."""
        self._queued = 0
        """Cycles in _ready."""
        self._taking: list[BodyTruth] = []
        self._next = 0
        """The run the loop takes its cycles from, and the next one's index."""
        self._cond = threading.Condition()
        self._stop = False
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="mgemu-reference", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ loop side

    def next(self) -> BodyTruth:
        """The truth after the next control cycle (waits for the worker if it is behind)."""
        if self._next < len(self._taking):
            self._next += 1
            return self._taking[self._next - 1]
        with self._cond:
            while not self._ready:
                if self._stop:
                    raise EmulatorError("reference ahead: closed")
                if self._error is not None:
                    raise EmulatorError(f"reference world: {self._error!r}") from self._error
                self._cond.wait()
            run = self._ready.popleft()
            self._queued -= len(run)
            self._cond.notify_all()
        self._taking = run if isinstance(run, list) else self._truths(run)
        self._next = 1
        return self._taking[0]

    def close(self) -> None:
        """Stop the worker (its cycles not taken are dropped)."""
        with self._cond:
            self._stop = True
            self._ready.clear()
            self._cond.notify_all()
        self._thread.join()
        self._taking, self._next = [], 0

    def _truths(self, states: np.ndarray) -> list[BodyTruth]:
        """The truths at the ends of contact-free cycles (FULLPHYSICS states (n, k))."""
        n = len(states)
        tape = TruthTape(self.model, self.ids, n)
        tape.qpos[:] = states[:, self._qpos]
        tape.qvel[:] = states[:, self._qvel]
        tape.n = n  # the foot forces stay zero: no contact in these cycles
        t = tape.truth()
        fields = [getattr(t, f.name) for f in dataclasses.fields(BodyTruth)]  # (n, ...) each
        return [BodyTruth(*(f[i] for f in fields)) for i in range(n)]

    # ------------------------------------------------------------------ worker

    def _run(self) -> None:
        try:
            clear = self._gap_m(self._state) >= RETURN_GAP_M
            while self._room():
                clear = self._roll() if clear else self._step()
        except BaseException as exc:  # the loop re-raises it in next()
            with self._cond:
                self._error = exc
                self._cond.notify_all()

    def _room(self) -> bool:
        """Wait until the loop has taken enough; False once closed."""
        with self._cond:
            while not self._stop and self._queued >= AHEAD_CYCLES:
                self._cond.wait()
            return not self._stop

    def _put(self, run: list[BodyTruth] | np.ndarray) -> None:
        with self._cond:
            if not self._stop:
                self._ready.append(run)
                self._queued += len(run)
            self._cond.notify_all()

    def _roll(self) -> bool:
        """Roll a chunk clear of the table and hand out its cycles kept; whether the
        robot is still clear after them."""
        m, d, sub, ns = self.model, self._data, self.substeps, self._n_world
        warm = d.qacc_warmstart[None].copy()
        st, se = rollout.rollout(m, d, self._state[None], self._ctrl, initial_warmstart=warm)
        st, gap = st[0], se[0, :, ns:].min(axis=1)  # gap at the start of each step
        gap_end = np.r_[gap[1:], self._gap_m(st[-1])]
        ok = ((gap >= CLEAR_GAP_M) & (gap_end >= CLEAR_GAP_M)).reshape(-1, sub).all(axis=1)
        kept = len(ok) if ok.all() else int(np.argmin(ok))
        if 0 < kept < len(ok):  # the data's warm start after the last step kept
            ctrl = self._ctrl[:, : kept * sub]
            st = rollout.rollout(m, d, self._state[None], ctrl, initial_warmstart=warm)[0][0]
        if kept == 0:
            d.qacc_warmstart[:] = warm[0]
            return False
        ends = st[sub - 1 :: sub][:kept]
        self._state = ends[-1].copy()
        self._put(ends)
        self.rolled += kept
        return kept == len(ok)

    def _step(self) -> bool:
        """Step one cycle near the table and hand out its truth; whether the robot is
        clear enough after it to roll again."""
        m, d, ns = self.model, self._data, self._n_world
        mujoco.mj_setState(m, d, self._state, STATE_SPEC)
        for _ in range(self.substeps):
            mujoco.mj_step(m, d)
        mujoco.mj_getState(m, d, self._state, STATE_SPEC)
        gap = float(d.sensordata[ns:].min())  # at the start of the cycle's last step
        self._put([TruthReader(m, d, self.ids).read()])
        self.stepped += 1
        return gap >= RETURN_GAP_M

    def _gap_m(self, state: np.ndarray) -> float:
        """Smallest gap between the robot and the table at state [m]."""
        scratch = self._scratch
        mujoco.mj_setState(self.model, scratch, state, STATE_SPEC)
        mujoco.mj_forward(self.model, scratch)  # the gap depends on positions only
        return float(scratch.sensordata[self._n_world :].min())
