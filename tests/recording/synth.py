"""Synthetic CycleRecords, events and parameters for the recording tests."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from app.types.telemetry import BodyTruth, CycleRecord, Event


def body(rng: np.random.Generator, n_feet: int = 6) -> BodyTruth:
    """A BodyTruth of random numbers (six limbs of three joints)."""
    r = rng.standard_normal
    return BodyTruth(
        p_B_W=r(3),
        quat_W_B=r(4),
        twist_B_W=r(6),
        q_limbs_rad=r(3 * n_feet),
        foot_force_W=np.where(rng.random((n_feet, 1)) < 0.5, 0.0, r((n_feet, 3))),
        com_W=r(3),
        vcom_W=r(3),
    )


def cycle(rng: np.random.Generator, i: int, truth: bool, reference: bool) -> CycleRecord:
    """Cycle ``i`` at t = i ms with random arrays (scaled over many decades)."""

    def r(*shape: int) -> np.ndarray:
        return rng.standard_normal(shape) * 10.0 ** rng.integers(-12, 6, shape)

    return CycleRecord(
        t_s=i * 1e-3,
        wrench_raw_S=r(6),
        wrench_comp_B_W=r(6),
        q_arm_rad=r(7),
        qd_arm_rad_s=r(7),
        qd_cmd_rad_s=r(7),
        p_tip_W=r(3),
        quat_W_tip=r(4),
        dx=r(6),
        v=r(6),
        twist_cmd_W=r(6),
        safety_state=["ARMED", "RUNNING", "STOPPED"][i % 3],
        safety_reason="force limit" if i % 3 == 2 else "",
        truth=body(rng) if truth else None,
        reference=body(rng) if reference else None,
        q_arm_true_rad=r(7),
        extra={"energy_J": float(r(1)[0]), "tau_s": 0.5},
    )


def non_finite(rec: CycleRecord) -> CycleRecord:
    """rec with a NaN and an infinity in its raw wrench and ``dx`` beyond float32's range."""
    w = rec.wrench_raw_S.copy()
    w[[1, 4]] = np.nan, np.inf
    return dataclasses.replace(rec, wrench_raw_S=w, dx=rec.dx * 1e40)


def cycles(n: int, seed: int = 0) -> list[CycleRecord]:
    """n cycles: truth+reference, truth only, neither, in turn."""
    rng = np.random.default_rng(seed)
    return [cycle(rng, i, truth=i % 3 != 2, reference=i % 3 == 0) for i in range(n)]


def events() -> list[Event]:
    """A few events with JSON-native data."""
    return [
        Event(0.0, "start", "experiment started", {"name": "landing", "v_m_s": 0.13}),
        Event(0.0125, "safety", "force limit", {"axis": 2, "value_N": 93.25, "ok": False}),
        Event(0.02, "stop", "operator stop", {}),
    ]


def params() -> list[tuple[float, dict[str, object]]]:
    """Two parameter sets."""
    return [
        (0.0, {"m": [6.0, 6.0, 6.0, 0.3, 0.3, 0.3], "K": [0.0] * 6, "gravity_m_s2": 9.8e-6}),
        (0.015, {"C": [1.5, 1.5, 1.5, 0.1, 0.1, 0.1], "tilt_deg": 10.0}),
    ]


def smooth_body(t: float, rng: np.random.Generator) -> BodyTruth:
    """A BodyTruth of smooth signals at time ``t`` [s], with sensor-like noise on the
    centre-of-mass velocity (draws three numbers from ``rng``)."""
    s = np.sin(t * np.arange(1, 19))
    return BodyTruth(
        p_B_W=0.3 + 0.01 * s[:3],
        quat_W_B=np.array([1.0, 0.0, 0.0, 0.0]) + 1e-3 * s[:4],
        twist_B_W=0.1 * s[:6],
        q_limbs_rad=s,
        foot_force_W=np.maximum(s.reshape(6, 3), 0.0),
        com_W=0.3 + 0.01 * s[3:6],
        vcom_W=0.1 * s[6:9] + 1e-4 * rng.standard_normal(3),
    )


def smooth_cycles(
    n: int, seed: int = 7, reference_until: int = 150, truth: bool = True
) -> list[CycleRecord]:
    """n cycles of smooth signals plus sensor-like noise (they compress like a real
    session); with ``truth`` the body truth throughout and the reference world for the
    first ``reference_until``, else neither (a hardware-like log).

    The defaults make the records of data/json_log_v1.mcap (test_json_logs holds them to
    it); benchmarks/bench_recording.py draws its records here too."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        t = i * 1e-3
        s = np.sin(t * np.arange(1, 8))
        wrench_raw_S = s[:6] + 0.006 * rng.standard_normal(6)
        wrench_comp_B_W = s[:6] + 0.006 * rng.standard_normal(6)
        body_truth = smooth_body(t, rng) if truth else None
        reference = smooth_body(t, rng) if truth else None  # drawn each cycle: same stream
        out.append(
            CycleRecord(
                t_s=t,
                wrench_raw_S=wrench_raw_S,
                wrench_comp_B_W=wrench_comp_B_W,
                q_arm_rad=s,
                qd_arm_rad_s=s,
                qd_cmd_rad_s=s,
                p_tip_W=0.5 + 0.01 * s[:3],
                quat_W_tip=np.array([0.0, 1.0, 0.0, 0.0]),
                dx=0.01 * s[:6],
                v=0.1 * s[:6],
                twist_cmd_W=0.1 * s[:6],
                safety_state="RUNNING",
                truth=body_truth,
                reference=reference if i < reference_until else None,
                q_arm_true_rad=s if truth else None,
                extra={"energy_J": float(s[0])},
            )
        )
    return out


def json_fixture_items() -> list[object]:
    """Every record of data/json_log_v1.mcap in writing order (parameters, 101 cycles,
    the events, the other cycles)."""
    recs = smooth_cycles(200)
    return [params()[0], *recs[:101], *events(), *recs[101:]]


def preview_items() -> list[Any]:
    """One record of every /preview/* channel (both predicted worlds), and a plan attachment."""
    from app.types.execution import (
        Attachment,
        LinkRecord,
        PlanComparisonRecord,
        PlanError,
        PlanSample,
        PlanVerdict,
    )

    check = {
        "name": "escape velocity",
        "passed": True,
        "value": 0.01,
        "limit": 0.17,
        "unit": "m/s",
        "reason": "rebound 0.01 m/s < 0.17 m/s",
        "world": "reference",
    }
    q = np.array([1.0, 0.0, 0.0, 0.0])
    return [
        Attachment("plan.yaml", "application/yaml", b"name: p\n", 0.0),
        *(
            PlanSample(w, 0.001, 0.001, np.ones(3), q, np.zeros(3), np.zeros(3))
            for w in ("emulation", "reference")
        ),
        PlanError(0.002, 0.002, 1e-3, 2e-3, float("nan"), 0.0),
        LinkRecord(0.0, "uplink", "step", 0, "arrived", 0.0, 0.25),
        LinkRecord(0.0, "uplink", "step", 1, "lost", 0.0, None),
        PlanVerdict(0.0, "preview", "go", (check,)),
        PlanComparisonRecord(
            0.003, "p", {"delay_s": 0.25, "jitter_s": 0.0, "loss": 0.0}, {"samples": 3}, "completed"
        ),
    ]


def logged(values: Any) -> np.ndarray:
    """Values as a log stores measured and simulated quantities: rounded to the nearest
    float32 (app.recording.proto, 'Precision'), returned as float64."""
    return np.asarray(np.stack(values) if isinstance(values, list) else values, np.float32).astype(
        np.float64
    )
