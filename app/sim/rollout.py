r"""Batched landings in the reference world, at C speed, with :func:`mujoco.rollout`.

:func:`roll_landings` lands many :class:`~app.sim.landing_world.LandingCase` at once in a
:class:`~app.sim.landing_world.LandingWorld`: each case gets a copy of the compiled model
with its own surface tilt, friction and gravity, starts with its lowest point
:data:`~app.sim.landing_world.START_CLEARANCE_M` above the table, and is rolled out in
chunks until it has left the surface, come to rest, or run out of time.

Steps: near and on the table, the model's own time step (0.5 ms): twice that step
throughout changed 9 verdicts (F/T range, all feet, safe) among the 512 candidates of
``mgemu find-landing astro_landing --vary approach_velocity=0.02:0.3 --vary
pitch_deg=-20:20``. Clear of the table, one step per control cycle (1 ms), as the plan
preview takes them (:mod:`app.sim.cycle_rollout`, whose speculative coarse stretches this
batches: each case's model in a chunk is its coarse or its fine variant): a one-foot
landing rocks, flies for 0.2-2 s with its CoM still closing and touches down again, and
~45 % of its time is such flights. The start is 1 mm from the table, so the flight before
the first touch-down is already in the world's steps (a closed-form ballistic start would
save nothing). Outcomes agree with the world's steps throughout (``coarse_steps=False``)
to ~1e-8 (restitution, forces; ``tests/sim/test_rollout.py``); on a 16 x 32 grid of
those ranges (stance, Itokawa, 8 s windows) every verdict of the coarse stage is the same,
with 1.37x fewer steps.

Cost: the physics is ~93 % of it (``benchmarks/bench_landing_rollout.py`` prints the
ratio to a bare ``mujoco.rollout`` of the same simulated time); ~70 % of the steps are
the fine ones near and on the table, which is what limits it (an RK4 step ~34 µs CPU).
Coarser flight steps are not possible: the table's overdamped mode (-1760 1/s) leaves
RK4's stability region above 1.58 ms. One tracker takes each chunk of all cases at once.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import rollout

from app.errors import EmulatorError
from app.sim.cycle_rollout import clear_at, coarse_kept, cycle_models, fine_returns
from app.sim.landing_world import LandingCase, LandingWorld, surface_normal_W

SEPARATED_S = 0.03
"""Time out of contact, moving away, after which a landing has left the surface [s]."""
REST_SPEED_M_S = 1e-3
REST_RATE_RAD_S = 1e-2
REST_S = 0.2
"""In contact, slower than REST_SPEED_M_S and REST_RATE_RAD_S for REST_S: at rest."""


@dataclass(frozen=True)
class LandingOutcomes:
    """What the reference world did with each case (arrays over the cases, SI units)."""

    contact: np.ndarray
    """(n,) the robot touched the table."""
    kind: np.ndarray
    """(n,) str: 'left' (left the surface) | 'rest' | 'window' (still on it at the time
    limit) | 'no contact'."""
    t_touch_s: np.ndarray
    """(n,) first contact [s] (nan: none)."""
    t_end_s: np.ndarray
    """(n,) when it left the surface, came to rest or the window closed [s]."""
    v_in_W: np.ndarray
    """(n, 3) emulated-body centre-of-mass velocity at touch-down [m/s]."""
    v_out_W: np.ndarray
    """(n, 3) the same when it left (or rested; at the window's end otherwise) [m/s]."""
    restitution: np.ndarray
    """(n,) normal rebound speed / normal approach speed [-]."""
    peak_force_N: np.ndarray
    """(n,) largest total contact force on the robot [N]."""
    peak_foot_force_N: np.ndarray
    """(n,) largest contact force on one foot [N]."""
    feet_max: np.ndarray
    """(n,) most feet on the table at once."""
    hull_contact: np.ndarray
    """(n,) the robot's body (not a foot) touched the table."""
    peak_wrench_S: np.ndarray
    """(n, 6) largest |wrench| per axis the testbed's F/T sensor would read (the payload's
    1 g weight included) [N, N m]."""
    flange_min_W: np.ndarray
    flange_max_W: np.ndarray
    """(n, 3) box the arm's flange would sweep [m]."""
    peak_flange_speed_m_s: np.ndarray
    peak_rate_rad_s: np.ndarray
    """(n,) largest flange speed [m/s] and angular rate [rad/s]."""
    case_steps: np.ndarray
    """(n,) physics steps rolled out per case (to the end of its last chunk; coarse and
    fine, the speculative coarse ones not kept included)."""
    t_rolled_s: np.ndarray
    """(n,) simulated time each case was rolled out to (its last chunk's last step kept) [s]."""


_ENDS = ("left", "rest", "window", "no contact")
"""How a landing can end, in the order that decides a tie within one step."""


class _Tracks:
    """Running landing metrics of every case, fed chunk by chunk of rolled-out steps (all
    the chunk's cases at once: numpy over (cases, steps))."""

    def __init__(self, normals_W: np.ndarray, windows_s: np.ndarray) -> None:
        n = len(normals_W)
        self.normal = normals_W
        self.window_s = windows_s
        self.t_touch = np.full(n, np.nan)
        self.last_contact_t = np.full(n, -np.inf)
        self.last_busy_t = np.full(n, -np.inf)
        """Last step that was not slow-and-in-contact (for the rest test)."""
        self.v_in = np.full((n, 3), np.nan)
        self.peak_force = np.zeros(n)
        self.peak_foot_force = np.zeros(n)
        self.feet_max = np.zeros(n, dtype=int)
        self.hull = np.zeros(n, dtype=bool)
        self.peak_wrench = np.zeros((n, 6))
        self.flange_min = np.full((n, 3), np.inf)
        self.flange_max = np.full((n, 3), -np.inf)
        self.peak_v_flange = np.zeros(n)
        self.peak_rate = np.zeros(n)
        self.kind = np.full(n, "", dtype=object)
        self.t_end = np.full(n, np.nan)
        self.v_out = np.full((n, 3), np.nan)
        self.steps = np.zeros(n, dtype=int)
        """Physics steps rolled out (coarse and fine; speculative ones not kept included)."""
        self.t_rolled = np.zeros(n)

    def update(self, cases: np.ndarray, r: dict[str, np.ndarray], kept: np.ndarray) -> np.ndarray:
        """Take one chunk: rows of r (arrays over (k cases, steps)) for cases (k,), of
        which the first kept (k,) >= 1 steps count; -> (k,) bool, the landing is decided."""
        t = r["t"]
        rows = np.arange(len(cases))
        valid = np.arange(t.shape[1]) < kept[:, None]
        self.t_rolled[cases] = t[rows, kept - 1]
        foot = np.linalg.norm(r["foot_force_W"], axis=-1)  # (k, n, n_feet)
        hull = np.linalg.norm(r["hull_force_W"], axis=-1) > 0.0
        contact = ((foot > 0.0).any(axis=-1) | hull) & valid
        first = np.isnan(self.t_touch[cases]) & contact.any(axis=1)
        at = np.argmax(contact, axis=1)
        self.t_touch[cases[first]] = t[rows[first], at[first]]
        self.v_in[cases[first]] = r["vcom_W"][rows[first], at[first]]
        t_touch = self.t_touch[cases][:, None]
        touched = t >= t_touch  # all False while t_touch is nan
        last_c = np.maximum.accumulate(
            np.where(contact, t, self.last_contact_t[cases][:, None]), axis=1
        )
        speed = np.linalg.norm(r["vcom_W"], axis=-1)
        rate = np.linalg.norm(r["w_W"], axis=-1)
        slow = contact & (speed < REST_SPEED_M_S) & (rate < REST_RATE_RAD_S)
        last_busy = np.maximum.accumulate(
            np.where(slow, self.last_busy_t[cases][:, None], t), axis=1
        )
        away = np.einsum("knj,kj->kn", r["vcom_W"], self.normal[cases]) > 0
        late = (t - np.nan_to_num(t_touch, nan=0.0)) >= self.window_s[cases][:, None]
        ends = (
            np.stack(
                [
                    touched & ~contact & (t - last_c >= SEPARATED_S) & away,
                    touched & slow & (t - last_busy >= REST_S),
                    late & touched,
                    late & ~touched,
                ]
            )
            & valid
        )  # (4, k, n), in _ENDS' order
        ended = ends.any(axis=0)
        decided = ended.any(axis=1)
        stop = np.where(decided, np.argmax(ended, axis=1), kept - 1)
        self._peaks(cases, r, foot, hull, np.arange(t.shape[1]) <= stop[:, None])
        self.last_contact_t[cases] = last_c[rows, stop]
        self.last_busy_t[cases] = last_busy[rows, stop]
        d, c = rows[decided], cases[decided]
        kind = np.argmax(ends[:, d, stop[d]], axis=0)
        self.kind[c] = np.asarray(_ENDS, dtype=object)[kind]
        self.t_end[c] = np.select(
            [kind == 0, kind == 1], [last_c[d, stop[d]], last_busy[d, stop[d]]], t[d, stop[d]]
        )
        self.v_out[c] = r["vcom_W"][d, stop[d]]
        return decided

    def _peaks(
        self,
        cases: np.ndarray,
        r: dict[str, np.ndarray],
        foot: np.ndarray,
        hull: np.ndarray,
        m: np.ndarray,
    ) -> None:
        """Peaks over the steps m (k, n) of the chunk."""
        m3 = m[..., None]
        total = np.linalg.norm(r["foot_force_W"].sum(axis=-2) + r["hull_force_W"], axis=-1)
        self.peak_force[cases] = np.maximum(
            self.peak_force[cases], np.where(m, total, 0.0).max(axis=1)
        )
        peak_foot = np.where(m3, foot, 0.0).max(axis=(1, 2))
        self.peak_foot_force[cases] = np.maximum(self.peak_foot_force[cases], peak_foot)
        feet = np.where(m, (foot > 0.0).sum(axis=-1), 0).max(axis=1)
        self.feet_max[cases] = np.maximum(self.feet_max[cases], feet)
        self.hull[cases] |= (hull & m).any(axis=1)
        wrench = np.where(m3, np.abs(r["wrench_S"]), 0.0).max(axis=1)
        self.peak_wrench[cases] = np.maximum(self.peak_wrench[cases], wrench)
        fl = r["flange_W"]
        self.flange_min[cases] = np.minimum(
            self.flange_min[cases], np.where(m3, fl, np.inf).min(axis=1)
        )
        self.flange_max[cases] = np.maximum(
            self.flange_max[cases], np.where(m3, fl, -np.inf).max(axis=1)
        )
        v_fl = np.where(m, np.linalg.norm(r["v_flange_W"], axis=-1), 0.0).max(axis=1)
        self.peak_v_flange[cases] = np.maximum(self.peak_v_flange[cases], v_fl)
        rate = np.where(m, np.linalg.norm(r["w_W"], axis=-1), 0.0).max(axis=1)
        self.peak_rate[cases] = np.maximum(self.peak_rate[cases], rate)


def roll_landings(
    world: LandingWorld,
    cases: list[LandingCase],
    threads: int = 1,
    window_s: float | Sequence[float] = 1.5,
    chunk_steps: int = 100,
    coarse_steps: bool = True,
) -> LandingOutcomes:
    """Land every case in the reference world (batched; ``threads`` MuJoCo threads).

    window_s: time allowed after touch-down (and before it) to leave or come to rest [s],
    one for all or one per case. chunk_steps: physics steps per rollout call; decided
    cases drop out between calls. coarse_steps: flights clear of the table in one step
    per control cycle (app.sim.cycle_rollout); False: the world's own steps throughout
    (the reference the coarse ones are tested against).
    """
    if not cases:
        raise EmulatorError("roll_landings: no cases")
    keys = [(c.tilt_deg, c.friction, c.gravity_m_s2) for c in cases]
    sub = world.cfg.loop.physics_substeps
    fast = coarse_steps and cycle_models(world, sub).coarse_ok
    surfaces = list(dict.fromkeys(keys))
    gaps = {k: cycle_models(world, sub, k) for k in surfaces} if fast else {}
    fine = {k: gaps[k].fine if fast else world.variant(*k) for k in surfaces}
    state = np.stack([world.initial_state(c) for c in cases])
    windows = np.broadcast_to(np.asarray(window_s, dtype=float), (len(cases),))
    normals = np.array([surface_normal_W(c.tilt_deg) for c in cases])
    tracks = _Tracks(normals, windows.astype(float))
    model0 = fine[keys[0]]  # every variant has its sizes
    datas = [mujoco.MjData(model0) for _ in range(max(1, threads))]
    gap_data = mujoco.MjData(model0)
    coarse = [fast and clear_at(gaps[k], gap_data, s) for k, s in zip(keys, state, strict=True)]
    active = list(range(len(cases)))
    # Outputs allocated once and reused (views of the first k rows); the inputs are built
    # here with the model's state size, so mujoco's per-call checks are skipped.
    st_buf = np.empty((len(cases), chunk_steps, state.shape[1]))
    se_buf = np.empty((len(cases), chunk_steps, model0.nsensordata))
    with rollout.Rollout(nthread=threads if threads > 1 else 0) as pool:
        while active:
            k = len(active)
            st, se = st_buf[:k], se_buf[:k]
            pool.rollout(
                [gaps[keys[i]].coarse if coarse[i] else fine[keys[i]] for i in active],
                datas,
                np.ascontiguousarray(state[active]),
                nstep=chunk_steps,
                state=st,
                sensordata=se,
                skip_checks=True,
            )
            vals = world.read(st, se)
            kept = np.full(k, chunk_steps)
            for j, i in enumerate(active):
                if coarse[i]:
                    kept[j] = coarse_kept(gaps[keys[i]], gap_data, st[j], se[j])
                    coarse[i] = kept[j] == chunk_steps
                else:
                    coarse[i] = fast and fine_returns(gaps[keys[i]], se[j])
            rows = np.arange(k)[kept > 0]
            cases_k = np.asarray(active)
            tracks.steps[cases_k] += chunk_steps
            state[cases_k[rows]] = st[rows, kept[rows] - 1]
            decided = np.zeros(k, dtype=bool)
            if len(rows):
                decided[rows] = tracks.update(
                    cases_k[rows], {n: v[rows] for n, v in vals.items()}, kept[rows]
                )
            active = [i for i, d in zip(active, decided, strict=True) if not d]
    return _outcomes(tracks)


def _outcomes(tr: _Tracks) -> LandingOutcomes:
    v_in_n = -np.einsum("ij,ij->i", tr.v_in, tr.normal)
    with np.errstate(divide="ignore", invalid="ignore"):
        e = np.einsum("ij,ij->i", tr.v_out, tr.normal) / v_in_n
    return LandingOutcomes(
        contact=~np.isnan(tr.t_touch),
        kind=tr.kind.astype(str),
        t_touch_s=tr.t_touch,
        t_end_s=tr.t_end,
        v_in_W=tr.v_in,
        v_out_W=tr.v_out,
        restitution=e,
        peak_force_N=tr.peak_force,
        peak_foot_force_N=tr.peak_foot_force,
        feet_max=tr.feet_max,
        hull_contact=tr.hull,
        peak_wrench_S=tr.peak_wrench,
        flange_min_W=tr.flange_min,
        flange_max_W=tr.flange_max,
        peak_flange_speed_m_s=tr.peak_v_flange,
        peak_rate_rad_s=tr.peak_rate,
        case_steps=tr.steps,
        t_rolled_s=tr.t_rolled,
    )
