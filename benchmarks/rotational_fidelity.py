"""Rotational fidelity of off-centre impacts: the spin after the first impact, emulation
against the free-floating reference run beside it (the baseline of the same run), with the
energy restitution and the compression peak force of both worlds.

Run: python benchmarks/rotational_fidelity.py [--set KEY=VALUE ...] [--processes N]
(one full emulation per case; extra --set values apply to every case).

What limits it (measured with this script and --set; spin error of the probe on 15 deg /
ASTRO with 0.05 m/s lateral approach): the mount frame (R_F_B was Rx(pi) in the controller,
Ry(pi) in the plant) changed nothing (diagonal virtual inertia, payload CoM on B's z axis);
neither sensor delay and command latency 0 (+24 %), nor arm.ik.velocity_lead_s = 0 (ASTRO
+25 %), nor a 60 Hz servo (ASTRO +22 %) remove it. Holding ASTRO's limb posture against 1 g
(the limbs sagged 1.4 deg at the hip in the testbed, not in the reference; the servos'
gravity compensation, robot.limbs.gravity_compensation, is now the default) took ASTRO from
+21 % to +15 % (measured before it was), the rigid probe keeps +25 %. The contact itself
differs: on the probe the emulated tip takes +7 % tangential and +10 % angular impulse
about B for the same normal impulse (+2.6 %), the stick transient seeing the arm's real
inertia and servo rather than the free body's; the rest of the excess grows with the
virtual rotational inertia on the probe (m_rot = 5 kg m^2: +87 %) but shrinks on ASTRO (+6
%): not yet explained.
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor

from app.config import load
from app.experiments.runner import run_summary
from app.types.results import RunSummary

CASES: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("probe on a 15 deg table", "velocity_profile", ("surface.tilt_deg=15",)),
    ("ASTRO, 0.05 m/s lateral", "astro_landing", ("experiment.initial_twist_W=[0.05,0,0,0,0,0]",)),
    ("ASTRO, symmetric", "astro_landing", ()),
)


def _run(job: tuple[str, tuple[str, ...]]) -> RunSummary:
    experiment, sets = job
    return run_summary(load(experiment, list(sets), values={"loop.pacing": "free"}))


def _row(label: str, s: RunSummary) -> str:
    a, b = s.emulation.beyond_normal, s.reference.beyond_normal
    if a is None or b is None:
        return f"{label:26s}  no impact in one of the worlds"
    k = max(range(3), key=lambda i: abs(b.omega_after_rad_s[i]))
    if abs(b.omega_after_rad_s[k]) < 1e-4:  # the reference does not spin: the largest axis
        k = max(range(3), key=lambda i: abs(a.omega_after_rad_s[i]))
    err = s.fidelity.omega_after_error_pct if s.fidelity else None
    err_txt = f"{err:+9.1f}" if err is not None else "      n/a"
    return (
        f"{label:26s}  w{'xyz'[k]} {a.omega_after_rad_s[k]:+9.4f} {b.omega_after_rad_s[k]:+9.4f} "
        f"{err_txt}   {a.energy_restitution:6.3f} {b.energy_restitution:6.3f}   "
        f"{a.compression_peak_force_N:6.1f} {b.compression_peak_force_N:6.1f}   "
        f"{'yes' if s.valid else 'no'}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--processes", type=int, default=2)
    args = ap.parse_args()
    jobs = [(exp, (*sets, *args.set)) for _, exp, sets in CASES]
    with ProcessPoolExecutor(args.processes) as pool:
        summaries = list(pool.map(_run, jobs))
    print(
        f"{'case':26s}  {'axis':3s} {'emulated':>9s} {'reference':>9s} {'error %':>9s}"
        f"   {'e_E emu':>6s} {'e_E ref':>6s}   {'F_c emu':>6s} {'F_c ref':>6s}   valid"
    )
    print("  spin after impact [rad/s]; e_E energy restitution [-]; F_c compression peak [N]")
    for (label, _, _), s in zip(CASES, summaries, strict=True):
        print(_row(label, s))


if __name__ == "__main__":
    main()
