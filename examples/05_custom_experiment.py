"""05 · A custom experiment file.

An experiment is a YAML file that overrides the defaults (app/config_data/default.yaml):
here a probe landing on a softer, more damped table at 0.1 m/s. The file is
validated like every config: a wrong value is refused with its YAML path and range.

    python3 examples/05_custom_experiment.py
"""

from __future__ import annotations

import tempfile
import textwrap
from pathlib import Path

from app.config import load
from app.errors import ConfigError
from app.experiments.runner import run_experiment

EXPERIMENT = textwrap.dedent(
    """
    experiment:
      name: soft_table_probe
      description: a probe lands on a soft, damped table
      duration_s: 1.2
      start_height_m: 0.03
      landing_velocity_m_s: 0.1
    robot:
      payload: probe
    surface:
      stiffness_N_m: 8000.0
      damping_Ns_m: 186.0        # zeta 0.3 for the 12 kg emulated probe
    """
)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "soft_table_probe.yaml"
        path.write_text(EXPERIMENT)
        cfg = load(str(path))
        print(f"loaded {cfg.experiment.name}: {cfg.experiment.description}")
        s = run_experiment(cfg).summary
        for name, w in (("emulation", s.emulation), ("reference", s.reference)):
            if w.approach_velocity is None or w.restitution is None:
                print(f"{name:10s} no contact")
                continue
            v, e = w.approach_velocity, w.restitution
            print(f"{name:10s} approach {v:.4f} m/s, restitution {e:.3f}")

        bad = Path(tmp) / "bad.yaml"
        bad.write_text("surface:\n  tilt_deg: 80\n")
        try:
            load(str(bad))
        except ConfigError as exc:
            print(f"refused as expected: {exc}")


if __name__ == "__main__":
    main()
