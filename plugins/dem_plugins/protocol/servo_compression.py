"""Protocol ``servo_compression``: bring a packing to a target stress with servo walls.

Runs the scene until every servo wall's stress is within its tolerance of the target
*and* the unbalanced-force ratio is below ``unbalanced_ratio``, both holding for
``hold_checks`` consecutive checks (every ``check_every`` steps), or ``max_steps`` pass.
Returns the headline results: the final stresses [Pa], the unbalanced-force ratio [-], the
steps taken and whether it converged.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class Params(BaseModel):
    model_config = ConfigDict(extra="forbid")

    max_steps: int = Field(200_000, gt=0)
    check_every: int = Field(100, gt=0)
    hold_checks: int = Field(3, gt=0, description="consecutive converged checks required")
    unbalanced_ratio: float = Field(1e-3, gt=0, description="stop below this ratio [-]")


def run(sim, params: Params, walls=()) -> dict:
    """``walls``: the servo-wall handles returned by ``rigid_wall`` set-up."""
    servos = [w for w in walls if w.servo is not None]
    if not servos:
        raise ValueError("servo_compression needs at least one rigid_wall with a 'servo' block")
    held = 0
    steps = 0
    while steps < params.max_steps:
        sim.step(params.check_every)
        steps += params.check_every
        ok = all(w.converged for w in servos) and sim.unbalanced_force_ratio < params.unbalanced_ratio
        held = held + 1 if ok else 0
        if held >= params.hold_checks:
            break
    return {
        "converged": held >= params.hold_checks,
        "steps": steps,
        "stress": [w.sigma for w in servos],
        "target_stress": [w.servo.target_stress for w in servos],
        "unbalanced_force_ratio": sim.unbalanced_force_ratio,
    }


class ServoCompression:
    """Plugin object registered as ``servo_compression`` (group ``dem_core.protocols``)."""

    name = "servo_compression"
    Params = Params
    run = staticmethod(run)
