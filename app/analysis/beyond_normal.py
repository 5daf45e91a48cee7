r"""Impact fidelity beyond the normal axis: spin, tangential motion, slip and energy.

Per contact event (:func:`app.analysis.impacts.detect_contacts`), of a body given as the
velocity of its centre of mass ``vcom_W`` (n, 3) and the angular velocity of its base
``omega_W`` (n, 3):

- **after** the impact means the mean over :data:`AFTER_WINDOW_S` after the last foot
  lifted (cut at the next contact or the end): the compliant limbs ring for ~0.2 s after
  lift-off and swap angular momentum with the base, so B's angular velocity at the very
  end of the contact is not the body's spin (measured: ASTRO's reference base swings
  0.069-0.083 rad/s for 0.2 s, then stays at 0.0797);
- **energy restitution** :math:`e_E = \sqrt{E_{out}/E_{in}}` with
  :math:`E = \tfrac12 M v_c^2 + \tfrac12 \omega^T I_W \omega` (translational and
  rotational parts kept apart): it serves tilted and one-foot landings, where the normal
  CoM restitution is not a restitution (the body leaves spinning, its CoM may even keep
  moving toward the surface); the normal metric is marked not applicable when the spin
  takes more than :data:`MAX_SPIN_SHARE` of the outgoing energy or the CoM does not leave;
- **compression peak force**: the peak of the summed contact force after a centred moving
  average of :data:`COMPRESSION_FILTER_S`. The light table top is brought to the foot's
  speed in the first 1-2 ms (a spike: 40.4 N against a 32 N compression peak on
  astro_landing's reference); a 5 ms average takes a 1.5 ms spike to under a third while
  it lowers the ~140 ms half-sine of the compression by (pi 5/280)^2 / 6 < 0.1 %;
- **slip**: a foot slips when its tangential / normal force reaches
  :data:`SLIP_FRACTION` of mu (Coulomb's cone: a sticking foot stays inside it).
"""

from __future__ import annotations

import math

import numpy as np

from app.analysis.impacts import ContactEvent, tangential_normal_ratio
from app.types.results import BeyondNormal

AFTER_WINDOW_S = (0.1, 0.4)
"""After an impact: mean over this span after the contact ended [s]."""
COMPRESSION_FILTER_S = 0.005
"""Moving-average width that removes the first-touch spike [s]."""
SLIP_FRACTION = 0.97
"""A foot whose tangential / normal force reaches this fraction of mu slips [-]."""
MAX_SPIN_SHARE = 0.1
"""Share of the outgoing kinetic energy in spin above which the normal CoM restitution
does not apply [-]."""
MIN_NORMAL_N = 0.5
"""Normal force below which a foot's force ratio is not judged (touch and lift-off) [N]."""


def _after(t: np.ndarray, x: np.ndarray, ev: ContactEvent, t_next_s: float) -> np.ndarray:
    """Mean of x over AFTER_WINDOW_S after the event (cut at the next contact); x at the
    end of the event when that window holds no sample."""
    if not ev.ended:
        return x[-1]
    a, b = ev.t_end_s + AFTER_WINDOW_S[0], min(ev.t_end_s + AFTER_WINDOW_S[1], t_next_s)
    sel = (t >= a) & (t <= b)
    return x[sel].mean(axis=0) if sel.any() else x[ev.i_end]


def _kinetic(m: float, v: np.ndarray, w: np.ndarray, I_W: np.ndarray) -> tuple[float, float]:
    """(translational, rotational) kinetic energy [J]."""
    return 0.5 * m * float(v @ v), 0.5 * float(w @ I_W @ w)


def compression_peak(t: np.ndarray, F_sum: np.ndarray, ev: ContactEvent) -> float:
    """Peak norm of the summed force after the COMPRESSION_FILTER_S moving average [N]."""
    dt = float(np.median(np.diff(t))) if t.size > 1 else COMPRESSION_FILTER_S
    k = max(1, int(round(COMPRESSION_FILTER_S / dt)))
    f = np.linalg.norm(F_sum[max(ev.i_start - k, 0) : ev.i_end + k], axis=1)
    return float(np.convolve(f, np.ones(k) / k, mode="same").max()) if f.size else math.nan


def slipping_feet(
    foot_force_W: np.ndarray, normal_W: np.ndarray, mu: float, ev: ContactEvent
) -> tuple[int, ...]:
    """Feet whose tangential / normal force reached SLIP_FRACTION mu during the event."""
    F = foot_force_W[ev.i_start : ev.i_end]
    fn = F @ normal_W  # (m, k)
    ft = np.linalg.norm(F - fn[..., None] * normal_W, axis=2)
    judged = fn > MIN_NORMAL_N
    slip = judged & (ft >= SLIP_FRACTION * mu * np.where(judged, fn, 1.0))
    return tuple(np.flatnonzero(slip.any(axis=0)).tolist())


def beyond_normal(
    t_s: np.ndarray,
    foot_force_W: np.ndarray,
    vcom_W: np.ndarray,
    omega_W: np.ndarray,
    events: list[ContactEvent],
    normal_W: np.ndarray,
    mass_kg: float,
    inertia_W: np.ndarray,
    mu: float,
    index: int = 0,
) -> BeyondNormal:
    """Spin, tangential speed, energy restitution, compression peak and slip of one event.

    inertia_W: (3, 3) inertia of the whole emulated body about its CoM, in W [kg m^2].
    """
    ev = events[index]
    t_next = events[index + 1].t_start_s if index + 1 < len(events) else math.inf
    n = np.asarray(normal_W, dtype=float) / np.linalg.norm(normal_W)
    v0, w0 = vcom_W[max(ev.i_start - 1, 0)], omega_W[max(ev.i_start - 1, 0)]
    v1, w1 = _after(t_s, vcom_W, ev, t_next), _after(t_s, omega_W, ev, t_next)
    ke_in, ke_in_rot = _kinetic(mass_kg, v0, w0, inertia_W)
    ke_out, ke_out_rot = _kinetic(mass_kg, v1, w1, inertia_W)
    e_in, e_out = ke_in + ke_in_rot, ke_out + ke_out_rot
    spin_share = ke_out_rot / e_out if e_out > 0.0 else 0.0
    return BeyondNormal(
        omega_after_rad_s=(float(w1[0]), float(w1[1]), float(w1[2])),
        v_tangential_in_m_s=float(np.linalg.norm(v0 - (v0 @ n) * n)),
        v_tangential_out_m_s=float(np.linalg.norm(v1 - (v1 @ n) * n)),
        ke_in_trans_J=ke_in,
        ke_in_rot_J=ke_in_rot,
        ke_out_trans_J=ke_out,
        ke_out_rot_J=ke_out_rot,
        energy_restitution=math.sqrt(e_out / e_in) if e_in > 0.0 else math.nan,
        compression_peak_force_N=compression_peak(t_s, foot_force_W.sum(axis=1), ev),
        tangential_normal_ratio=tangential_normal_ratio(t_s, foot_force_W, n, ev),
        feet_slipping=slipping_feet(foot_force_W, n, mu, ev),
        normal_applies=bool(spin_share <= MAX_SPIN_SHARE and float(v1 @ n) > 0.0),
    )


def body_inertia_com_B(
    payload_mass_kg: float,
    payload_com_B: np.ndarray,
    payload_inertia_com: np.ndarray,
    extra_mass_kg: float,
    extra_inertia_diag: np.ndarray,
) -> np.ndarray:
    """(3, 3) inertia of the emulated body (payload + extra mass and inertia at B's origin)
    about its common centre of mass, axes of B [kg m^2] (parallel-axis theorem)."""
    M = payload_mass_kg + extra_mass_kg
    c = payload_mass_kg * np.asarray(payload_com_B, dtype=float) / M

    def shift(m: float, d: np.ndarray) -> np.ndarray:
        return m * (float(d @ d) * np.eye(3) - np.outer(d, d))

    return (
        np.asarray(payload_inertia_com, dtype=float)
        + shift(payload_mass_kg, np.asarray(payload_com_B, dtype=float) - c)
        + np.diag(np.asarray(extra_inertia_diag, dtype=float))
        + shift(extra_mass_kg, -c)
    )


def spin_error_pct(w_emu: tuple[float, ...], w_ref: tuple[float, ...]) -> float | None:
    """100 (w_emu - w_ref) / w_ref on the reference's largest component [%]; None when the
    reference does not spin (below 1e-4 rad/s)."""
    k = int(np.argmax(np.abs(w_ref)))
    if abs(w_ref[k]) < 1e-4:
        return None
    return 100.0 * (w_emu[k] - w_ref[k]) / w_ref[k]
