"""The JSON summary of one drop, as ``amb-drop --json`` prints it.

One definition shared by ``amb-drop`` (:mod:`amb_plant.cli`) and the campaign tasks
(:mod:`amb_plant.campaign.task`), so a campaign row carries exactly amb-drop's keys. The physics
keys come from :func:`amb_plant.metrics.drop_summary`; this module adds the run's identity and
cost. Keys: :data:`SUMMARY_KEYS` (SI; ``None`` where a quantity does not apply).
"""
from __future__ import annotations

from .metrics import drop_summary

#: Keys of the summary in their order; the physics keys between simulated_s and wall_s are those
#: of metrics.drop_summary (left catcher bearing).
SUMMARY_KEYS = (
    "cb", "seed", "simulated_s", "peak_contact_force_left_N", "peak_journal_radius_left_m",
    "orbit_angular_range_left_deg", "t_inner_race_spinup_s", "t_intermediate_race_spinup_s",
    "intermediate_to_inner_speed_ratio", "rub_heat_left_J_0p2s", "bearing_heat_left_J_0p2s",
    "rotor_speed_end_hz", "wall_s", "rhs_evals", "steps_accepted", "steps_rejected",
)


def summarise(result) -> dict:
    """The JSON summary of one :class:`~amb_plant.scenario.DropResult`, keys SUMMARY_KEYS."""
    t_rel = result.t - result.t_cut
    physics = drop_summary(t_rel, result.truth, result.params, result.catcher)
    out = {
        "cb": result.catcher,
        "seed": result.seed,
        "simulated_s": float(result.t_end - result.t_cut),
        **physics,
        "wall_s": result.wall_s,
        "rhs_evals": result.rhs_evals,
        "steps_accepted": result.steps_accepted,
        "steps_rejected": result.steps_rejected,
    }
    assert tuple(out) == SUMMARY_KEYS, tuple(out)
    return out
