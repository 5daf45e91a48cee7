r"""Batched landings in the reference world, at C speed, with :func:`mujoco.rollout`.

:func:`roll_landings` lands many :class:`~app.sim.landing_world.LandingCase` at once in a
:class:`~app.sim.landing_world.LandingWorld`: each case gets a copy of the compiled model
with its own surface tilt, friction and gravity, starts with its lowest point
:data:`~app.sim.landing_world.START_CLEARANCE_M` above the table, and is rolled out in
chunks until it has left the surface, come to rest, or run out of time.

Cost: the physics is ~95 % of it (``benchmarks/bench_landing_rollout.py`` prints the
ratio to a bare ``mujoco.rollout`` of the same steps). It runs at the model's own time
step: twice that step changed 9 verdicts (F/T range, all feet, safe) among the 512
candidates of ``mgemu find-landing astro_landing --vary approach_velocity=0.02:0.3
--vary pitch_deg=-20:20``, so the coarse stage keeps it.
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
    """(n,) simulated time each case was rolled out to (the end of its last chunk) [s]."""


class _Track:
    """Running landing metrics of one case, fed chunk by chunk of rolled-out steps."""

    def __init__(self, normal_W: np.ndarray, window_s: float) -> None:
        self.normal = normal_W
        self.window_s = window_s
        self.t_touch = np.nan
        self.last_contact_t = -np.inf
        self.last_busy_t = -np.inf
        """Last step that was not slow-and-in-contact (for the rest test)."""
        self.v_in = np.full(3, np.nan)
        self.peak_force = 0.0
        self.peak_foot_force = 0.0
        self.feet_max = 0
        self.hull = False
        self.peak_wrench = np.zeros(6)
        self.flange_min = np.full(3, np.inf)
        self.flange_max = np.full(3, -np.inf)
        self.peak_v_flange = 0.0
        self.peak_rate = 0.0
        self.kind = ""
        self.t_end = np.nan
        self.v_out = np.full(3, np.nan)
        self.steps = 0
        """Physics steps rolled out (coarse and fine; speculative ones not kept included)."""
        self.t_rolled = 0.0

    def update(self, r: dict[str, np.ndarray]) -> bool:
        """Take one chunk (arrays over its steps); True once the landing is decided."""
        t = r["t"]
        self.t_rolled = float(t[-1])
        foot = np.linalg.norm(r["foot_force_W"], axis=-1)  # (k, n_feet)
        hull = np.linalg.norm(r["hull_force_W"], axis=-1) > 0.0
        contact = (foot > 0.0).any(axis=-1) | hull
        if np.isnan(self.t_touch) and contact.any():
            first = int(np.argmax(contact))
            self.t_touch, self.v_in = float(t[first]), r["vcom_W"][first].copy()
        touched = t >= self.t_touch  # all False while t_touch is nan
        last_c = np.maximum.accumulate(np.where(contact, t, self.last_contact_t))
        speed = np.linalg.norm(r["vcom_W"], axis=-1)
        rate = np.linalg.norm(r["w_W"], axis=-1)
        slow = contact & (speed < REST_SPEED_M_S) & (rate < REST_RATE_RAD_S)
        last_busy = np.maximum.accumulate(np.where(slow, self.last_busy_t, t))
        left = touched & ~contact & (t - last_c >= SEPARATED_S) & (r["vcom_W"] @ self.normal > 0)
        rest = touched & slow & (t - last_busy >= REST_S)
        late = (t - np.nan_to_num(self.t_touch, nan=0.0)) >= self.window_s
        ends = {"left": left, "rest": rest, "window": late & touched, "no contact": late & ~touched}
        hits = {k: int(np.argmax(v)) for k, v in ends.items() if v.any()}
        stop = min(hits.values()) if hits else len(t) - 1
        self._peaks(r, foot, hull, slice(0, stop + 1))
        self.last_contact_t, self.last_busy_t = float(last_c[stop]), float(last_busy[stop])
        if not hits:
            return False
        self.kind = min(hits, key=lambda k: hits[k])
        self.t_end = {
            "left": float(last_c[stop]),
            "rest": float(last_busy[stop]),
        }.get(self.kind, float(t[stop]))
        self.v_out = r["vcom_W"][stop].copy()
        return True

    def _peaks(
        self, r: dict[str, np.ndarray], foot: np.ndarray, hull: np.ndarray, k: slice
    ) -> None:
        total = np.linalg.norm(r["foot_force_W"][k].sum(axis=-2) + r["hull_force_W"][k], axis=-1)
        self.peak_force = max(self.peak_force, float(total.max()))
        self.peak_foot_force = max(self.peak_foot_force, float(foot[k].max()))
        self.feet_max = max(self.feet_max, int((foot[k] > 0.0).sum(axis=-1).max()))
        self.hull = self.hull or bool(hull[k].any())
        self.peak_wrench = np.maximum(self.peak_wrench, np.abs(r["wrench_S"][k]).max(axis=0))
        self.flange_min = np.minimum(self.flange_min, r["flange_W"][k].min(axis=0))
        self.flange_max = np.maximum(self.flange_max, r["flange_W"][k].max(axis=0))
        v_fl = np.linalg.norm(r["v_flange_W"][k], axis=-1).max()
        self.peak_v_flange = max(self.peak_v_flange, float(v_fl))
        self.peak_rate = max(self.peak_rate, float(np.linalg.norm(r["w_W"][k], axis=-1).max()))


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
    fast = coarse_steps and sub > 1
    surfaces = list(dict.fromkeys(keys))
    gaps = {k: cycle_models(world, sub, k) for k in surfaces} if fast else {}
    fine = {k: gaps[k].fine if fast else world.variant(*k) for k in surfaces}
    state = np.stack([world.initial_state(c) for c in cases])
    windows = np.broadcast_to(np.asarray(window_s, dtype=float), (len(cases),))
    normals = [surface_normal_W(c.tilt_deg) for c in cases]
    tracks = [_Track(n, float(w)) for n, w in zip(normals, windows, strict=True)]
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
            still = []
            for j, i in enumerate(active):
                tracks[i].steps += chunk_steps
                kept = chunk_steps
                if coarse[i]:
                    kept = coarse_kept(gaps[keys[i]], gap_data, st[j], se[j])
                    coarse[i] = kept == chunk_steps
                else:
                    coarse[i] = fast and fine_returns(gaps[keys[i]], se[j])
                if kept > 0:
                    state[i] = st[j, kept - 1]
                    if tracks[i].update({n: v[j, :kept] for n, v in vals.items()}):
                        continue
                still.append(i)
            active = still
    return _outcomes(tracks)


def _outcomes(tracks: list[_Track]) -> LandingOutcomes:
    def arr(name: str, dtype: type = float) -> np.ndarray:
        return np.array([getattr(tr, name) for tr in tracks], dtype=dtype)

    v_in, v_out = arr("v_in"), arr("v_out")
    normals = np.array([tr.normal for tr in tracks])
    v_in_n = -np.einsum("ij,ij->i", v_in, normals)
    with np.errstate(divide="ignore", invalid="ignore"):
        e = np.einsum("ij,ij->i", v_out, normals) / v_in_n
    return LandingOutcomes(
        contact=~np.isnan(arr("t_touch")),
        kind=arr("kind", str),
        t_touch_s=arr("t_touch"),
        t_end_s=arr("t_end"),
        v_in_W=v_in,
        v_out_W=v_out,
        restitution=e,
        peak_force_N=arr("peak_force"),
        peak_foot_force_N=arr("peak_foot_force"),
        feet_max=arr("feet_max", int),
        hull_contact=arr("hull", bool),
        peak_wrench_S=arr("peak_wrench"),
        flange_min_W=arr("flange_min"),
        flange_max_W=arr("flange_max"),
        peak_flange_speed_m_s=arr("peak_v_flange"),
        peak_rate_rad_s=arr("peak_rate"),
        case_steps=arr("steps", int),
        t_rolled_s=arr("t_rolled"),
    )
