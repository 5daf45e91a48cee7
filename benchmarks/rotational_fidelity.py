"""Rotational fidelity of off-centre impacts: the spin after the first impact, emulation
against the free-floating reference run beside it (the baseline of the same run), with the
energy restitution and the compression peak force of both worlds.

Run: python benchmarks/rotational_fidelity.py [--set KEY=VALUE ...] [--processes N]
(one full emulation per case; extra --set values apply to every case).

Measured (probe on 15 deg / ASTRO with 0.05 m/s lateral approach / symmetric ASTRO's
pitch [rad/s]): -26.0 % / +2.4 % / -0.0019 against 0 with the presets' force predictor;
-31.6 % / -0.5 % / -0.0098 with the predictor regressing on F_c (before the stiffness came
from the measured force); +23.1 % / +11.3 % / -0.0035 in mode ``lead``.

What limits it: the reference's spin is the small remainder of a large swing while the foot
sticks (probe: +0.043 rad/s at 1.60 s, then -0.035 at lift-off; ASTRO alike), and the
emulated stick is not a rigid constraint but a loop through the arm. Measured with
--set, each factor alone on the probe:

- the arm's servo (arm.servo.bandwidth_hz = 25, closed-loop natural frequency 63 rad/s):
  over the 0.19 s contact B's measured rotation rate misses the command by 0.0136 rad/s rms
  (24 % of its 0.057 peak; the IK reproduces the command to 3e-4). With ideal sensing and
  command path (arm.encoders.enabled=false, sensor.delay_s=0,
  controller.command_latency_s=0, arm.servo.velocity_time_constant_s=0) and mode ``lead``
  the spin converges with the servo's stiffness: 25 / 50 / 100 Hz give +22.7 / +5.2 /
  -2.4 % (tracking error 0.0134 / 0.0041 / 0.0014 rad/s rms). Sensing and delays alone
  are not it: ideal sensing at 25 Hz +22.7 % (lead), -23.9 % (predictor). ASTRO, same
  settings: +6.0 / +5.7 / -9.0 %, pitch -0.0034 / -0.0021 / -0.0005 rad/s. It is the
  servo's give under the contact load, not its command response: inverting the servo's
  model (arm.ik.servo_feedforward) makes the tracking worse (0.0109 -> 0.0162 rad/s rms
  against the virtual body, ideal sensing); feeding the servo's modelled give under the
  measured wrench forward (a prototype, joint stiffness from the plant: the command plus
  z with k_v z' + k_p z = -J^T w_B) turned the contact unstable (energy restitution 0.53
  against 0.83, the run invalid).
- the predictor's tangential axes: it regresses each axis' force on B's position, and a
  stuck foot's tangential force is no spring in B's position (the estimate jumps between 0
  and 40 kN/m within the contact; the predicted tangential force overshoots the foot's by
  up to 3.5 N): predicting the normal (z) axis only gives +20.0 % / +9.3 %. Regressing on
  the contact point's position (B's rotation included, the wrench's line of action)
  changed nothing (-26.1 %); a goodness-of-fit gate (r^2 >= 0.9) +27.9 % / +6.9 % but
  the probe's energy restitution 0.877 against 0.834. With the predictor a stiffer servo
  does not converge (ideal sensing, 100 Hz: -51 % / -17 %).
- the spin is ill-conditioned in the loop's details, not the reference's: the reference
  keeps -0.0352 rad/s at friction 0.8 and 1.0 (sticking), the emulation goes -39.8 / -47.0
  %; IK gain 50 / 100 1/s -40.7 / +12.4 %; arm.ik.servo_feedforward -57.3 %; a 12.5 Hz
  servo +87 %.

So the 5 % aim needs a joint servo of about 50 Hz or more (the ideal loop's +5.2 % at 50
Hz) and a delay compensation that leaves a stuck foot's tangential force alone without
giving the delay back (neither the lead nor the predictor here); no controller change
found brings the realistic 25 Hz arm within 5 % on all three cases. Ruled out earlier: the
mount frame (R_F_B was Rx(pi) in the controller, Ry(pi) in the plant); the limbs' sag under
1 g (robot.limbs.gravity_compensation, the default, took ASTRO from +21 % to +15 %).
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
