r"""A reference-world rollout sampled every control cycle, in one physics step per cycle
while the robot is clear of the table.

The reference world steps at the testbed's physics step (``loop.dt /
loop.physics_substeps``, 0.5 ms): the table's contact model needs it (a coarser step is
refused by :mod:`app.config`'s table check). Away from the table nothing needs it: the free
body and its limb servos are smooth, and MuJoCo's RK4 at one step per 1 ms cycle agrees
with two 0.5 ms steps to ~5e-7 of the limbs' peak joint speed before touchdown
(``soft_landing``). A plan's robot spends most of its time in flight (``soft_landing``:
97 % of its cycles more than :data:`CLEAR_GAP_M` from the table), so :func:`roll_cycles`
takes a cycle in one step wherever that is safe and in the fine steps elsewhere:

- a **coarse** stretch is rolled out speculatively, a chunk at a time, and kept up to the
  first step that starts or ends less than :data:`CLEAR_GAP_M` from the table (any geom
  that can collide with it: the feet and the hull, measured by MuJoCo distance sensors).
  To touch the table within a 1 ms step whose both ends are 1 mm clear, a point would
  have to accelerate by ~8000 m/s^2: no contact ever happens in a coarse step;
- a **fine** stretch takes ``physics_substeps`` steps per cycle, as the world's own model,
  and hands back to coarse steps once the robot is :data:`RETURN_GAP_M` clear again.

:func:`app.sim.rollout.roll_landings` batches the same stretches over many landings
(:func:`coarse_kept`, :func:`fine_returns`, :func:`clear_at`; :func:`cycle_models` with a
surface gives a LandingWorld.variant's pair). One coarse step is 1 ms at most: RK4 leaves
its stability region on the table's overdamped mode (-1760 1/s) above 1.58 ms.

Outputs per control cycle: the state at its end, and the world's sensors as MuJoCo computes
them at the start of the cycle's last physics step (its middle in fine stretches, as the
simulated testbed's contact forces after its two steps; its start in coarse stretches,
where no contact force can be and the CoM velocity and the F/T wrench change smoothly).
"""

from __future__ import annotations

import copy
import threading
import weakref
from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import rollout

from app.errors import EmulatorError
from app.model.surface import surface_params
from app.sim.landing_world import STATE_SPEC, LandingWorld

CLEAR_GAP_M = 1e-3
"""A cycle is taken in one physics step when the robot is at least this far from the table
at both its ends [m]."""
RETURN_GAP_M = 2e-3
"""Fine steps hand back to coarse ones once the robot is this far from the table [m]."""
GAP_CUTOFF_M = 0.01
"""The distance sensors' range: a gap beyond it reads as this [m]."""
CHUNK_CYCLES = 100
"""Control cycles rolled out per mujoco.rollout call."""
RK4_STABLE_HS = 2.5
"""|s| h up to which a coarse step is taken on the table top's fastest mode s: RK4's
stability region reaches 2.785 on the negative real axis (astro_landing: 1.76 at 1 ms)."""


@dataclass(frozen=True)
class CycleModels:
    """The world's model with distance sensors to the table, at both steps."""

    fine: mujoco.MjModel
    """The world's physics step (``substeps`` a cycle)."""
    coarse: mujoco.MjModel
    """One step a cycle."""
    substeps: int
    n_world_sensors: int
    """The world's own sensordata come first (same addresses as LandingWorld.model's)."""
    coarse_ok: bool
    """Coarse steps are taken at all: substeps > 1 and the coarse step inside RK4's
    stability region on the table top's modes (RK4_STABLE_HS)."""


@dataclass(frozen=True)
class CycleRollout:
    """What :func:`roll_cycles` rolled out, per control cycle."""

    states: np.ndarray
    """(n, nstate) full physics state at the end of each cycle (STATE_SPEC)."""
    sensors: np.ndarray
    """(n, nsensordata of LandingWorld.model) the world's sensors at the start of the
    cycle's last physics step."""
    coarse: np.ndarray
    """(n,) bool: the cycle was one physics step."""


Surface = tuple[float, float, float]
"""(tilt [deg], friction [-], gravity [m/s^2]): a LandingWorld.variant's surface."""
_MODELS: weakref.WeakKeyDictionary[LandingWorld, dict[tuple[int, Surface | None], CycleModels]] = (
    weakref.WeakKeyDictionary()
)
_MODELS_KEPT = 64
"""Surface variants kept per world (a landing search's grid of tilts, frictions, gravities)."""
_MODELS_LOCK = threading.Lock()


def cycle_models(world: LandingWorld, substeps: int, surface: Surface | None = None) -> CycleModels:
    """The world's CycleModels for ``substeps`` physics steps a cycle, built on first use
    and kept with the world; surface: the models of that LandingWorld.variant instead."""
    with _MODELS_LOCK:
        kept = _MODELS.setdefault(world, {})
        base = kept.get((substeps, None))
        if base is None:
            base = kept[(substeps, None)] = _build(world, substeps)
        if surface is None:
            return base
        models = kept.get((substeps, surface))
        if models is None:
            if len(kept) >= _MODELS_KEPT:  # drop the variants, keep the compiled bases
                for key in [key for key in kept if key[1] is not None]:
                    del kept[key]
            models = kept[(substeps, surface)] = CycleModels(
                world.variant(*surface, base=base.fine),
                world.variant(*surface, base=base.coarse),
                substeps,
                base.n_world_sensors,
                base.coarse_ok,
            )
        return models


def _build(world: LandingWorld, substeps: int) -> CycleModels:
    spec = world.spec()
    geoms = add_gap_sensors(spec, world.model)
    fine = spec.compile()
    ref = world.model
    same = (
        fine.nsensor == ref.nsensor + len(geoms)
        and np.array_equal(fine.sensor_adr[: ref.nsensor], ref.sensor_adr)
        and fine.opt.timestep == ref.opt.timestep
        and mujoco.mj_stateSize(fine, STATE_SPEC) == mujoco.mj_stateSize(ref, STATE_SPEC)
    )
    if not same:
        raise EmulatorError("cycle_models: the gap model's state or sensors differ from the world")
    coarse = copy.deepcopy(fine)
    coarse.opt.timestep = fine.opt.timestep * substeps
    top = surface_params(world.cfg)
    s_top = np.abs(np.roots([top.top_mass_kg, top.damping_Ns_m, top.stiffness_N_m])).max()
    ok = substeps > 1 and s_top * coarse.opt.timestep <= RK4_STABLE_HS
    return CycleModels(fine, coarse, substeps, ref.nsensordata, bool(ok))


def add_gap_sensors(spec: mujoco.MjSpec, m: mujoco.MjModel) -> list[str]:
    """Add to spec (of model m) a distance sensor to the table (``GAP_CUTOFF_M`` range)
    for each geom that can collide with it, after the model's own sensors -> their
    geoms' names."""
    geoms = _table_colliders(m)
    for name in geoms:
        spec.add_sensor(
            name=f"gap_{name}",
            type=mujoco.mjtSensor.mjSENS_GEOMDIST,
            objtype=mujoco.mjtObj.mjOBJ_GEOM,
            objname=name,
            reftype=mujoco.mjtObj.mjOBJ_GEOM,
            refname="table",
            cutoff=GAP_CUTOFF_M,
        )
    return geoms


def _table_colliders(m: mujoco.MjModel) -> list[str]:
    """Names of the geoms that can collide with the table (contype/conaffinity)."""
    t = m.geom("table").id
    return [
        m.geom(g).name
        for g in range(m.ngeom)
        if g != t
        and m.geom_bodyid[g] != m.geom_bodyid[t]
        and (m.geom_contype[g] & m.geom_conaffinity[t] or m.geom_contype[t] & m.geom_conaffinity[g])
    ]


def roll_cycles(
    models: CycleModels, state0: np.ndarray, ctrl: np.ndarray, coarse_steps: bool = True
) -> CycleRollout:
    """Roll ctrl (n, nu), one row per control cycle (held through it), from state0
    (STATE_SPEC); coarse_steps=False takes every cycle in the fine steps (the reference the
    coarse ones are tested against)."""
    n, sub, ns = len(ctrl), models.substeps, models.n_world_sensors
    fine, coarse = models.fine, models.coarse
    data_fine, data_coarse = mujoco.MjData(fine), mujoco.MjData(coarse)
    states = np.empty((n, len(state0)))
    sensors = np.empty((n, ns))
    was_coarse = np.zeros(n, dtype=bool)
    state = np.asarray(state0, dtype=float)
    warm: np.ndarray | None = None  # the constraint solver's warm start, chunk to chunk
    use_coarse = coarse_steps and models.coarse_ok and clear_at(models, data_fine, state)
    c = 0
    while c < n:
        k = min(CHUNK_CYCLES, n - c)
        if use_coarse:
            st, se = rollout.rollout(
                coarse, data_coarse, state[None], ctrl[None, c : c + k], initial_warmstart=warm
            )
            st, se = st[0], se[0]
            p = coarse_kept(models, data_fine, st, se)
            states[c : c + p], sensors[c : c + p] = st[:p], se[:p, :ns]
            was_coarse[c : c + p] = True
            if p > 0:
                state = st[p - 1]
            # the solver's warm start after the chunk's last step, when that step is kept
            warm = data_coarse.qacc_warmstart[None].copy() if p == k else None
            use_coarse = p == k
            c += p
        else:
            u = np.repeat(ctrl[c : c + k], sub, axis=0)[None]
            st, se = rollout.rollout(fine, data_fine, state[None], u, initial_warmstart=warm)
            st, se = st[0], se[0]
            warm = data_fine.qacc_warmstart[None].copy()
            states[c : c + k] = st[sub - 1 :: sub]
            sensors[c : c + k] = se[sub - 1 :: sub, :ns]
            state = st[-1]
            use_coarse = coarse_steps and models.coarse_ok and fine_returns(models, se)
            c += k
    return CycleRollout(states=states, sensors=sensors, coarse=was_coarse)


def clear_at(models: CycleModels, data: mujoco.MjData, state: np.ndarray) -> bool:
    """Coarse steps may start at state (STATE_SPEC): the robot is RETURN_GAP_M clear of the
    table (data: an MjData of models.fine)."""
    return _gap_m(models, data, state) >= RETURN_GAP_M


def coarse_kept(models: CycleModels, data: mujoco.MjData, st: np.ndarray, se: np.ndarray) -> int:
    """How many steps of a speculative coarse stretch, states st (k, nstate) and sensors se
    (k, nsensordata of models.coarse), to keep: those before the first that starts or ends
    less than CLEAR_GAP_M from the table (data: an MjData of models.fine)."""
    gap = se[:, models.n_world_sensors :].min(axis=1)  # at the start of each step
    gap_end = np.r_[gap[1:], _gap_m(models, data, st[-1])]
    clear = (gap >= CLEAR_GAP_M) & (gap_end >= CLEAR_GAP_M)
    return len(st) if clear.all() else int(np.argmin(clear))


def fine_returns(models: CycleModels, se: np.ndarray) -> bool:
    """A fine stretch with sensors se (k, nsensordata of models.fine) hands back to coarse
    steps: the robot was RETURN_GAP_M clear of the table at the start of its last step."""
    return bool(se[-1, models.n_world_sensors :].min() >= RETURN_GAP_M)


def _gap_m(models: CycleModels, data: mujoco.MjData, state: np.ndarray) -> float:
    """Smallest gap between the robot and the table at state [m] (GAP_CUTOFF_M beyond)."""
    mujoco.mj_setState(models.fine, data, state, STATE_SPEC)
    mujoco.mj_forward(models.fine, data)  # the gap depends on positions only
    return float(data.sensordata[models.n_world_sensors :].min())
