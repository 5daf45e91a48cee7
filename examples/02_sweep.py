"""02 · A parameter sweep: restitution error against the F/T sensor's delay.

Runs one velocity-profile experiment per sensor delay (in worker processes), then prints
the emulation's restitution beside the reference's for each, as ``mgemu sweep`` does: once
on the preset's realistic arm (encoders, command latency, drive lag: ``arm.encoders``,
``arm.servo``) and once on an ideal arm (exact joint readings, no latency or lag), so the
sensor delay's share of the error stands apart from the arm's own.

    python3 examples/02_sweep.py              # 0, 5, 10, 20 ms
    python3 examples/02_sweep.py --short      # 0 and 10 ms, shorter runs
"""

from __future__ import annotations

import argparse

from app.config import Config, load
from app.experiments.sweep import run_sweep


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--short", action="store_true", help="two delays, shorter runs")
    args = parser.parse_args(argv)
    delays_s = [0.0, 0.01] if args.short else [0.0, 0.005, 0.01, 0.02]
    overrides = (
        ["experiment.start_height_m=0.04", "experiment.duration_s=1.2"] if args.short else []
    )
    ideal = [
        "arm.encoders.enabled=false",
        "controller.command_latency_s=0",
        "arm.servo.velocity_time_constant_s=0",
    ]
    for arm, extra in (("realistic", []), ("ideal", ideal)):
        cfg = load("velocity_profile", overrides + extra)
        print(f"{arm} arm:")
        _sweep(cfg, delays_s)


def _sweep(cfg: Config, delays_s: list[float]) -> None:
    """One row per sensor delay: restitution of both worlds and the error [%]."""
    rows = run_sweep(
        cfg,
        "sensor.delay_s",
        delays_s,
        processes=2,
        progress=lambda done, total: print(f"{done}/{total} runs done"),
    )
    print(f"{'delay [ms]':>10s}{'e emulation':>14s}{'e reference':>14s}{'error [%]':>11s}")
    for row in rows:
        if row.summary is None:
            print(f"{1e3 * row.value:10.1f}  failed: {row.error}")
            continue
        e_emu = row.summary.emulation.restitution
        e_ref = row.summary.reference.restitution
        if e_emu is None or e_ref is None:
            print(f"{1e3 * row.value:10.1f}  no impact")
            continue
        err = 100 * (e_emu - e_ref) / e_ref
        print(f"{1e3 * row.value:10.1f}{e_emu:14.3f}{e_ref:14.3f}{err:+11.1f}")


if __name__ == "__main__":
    main()
