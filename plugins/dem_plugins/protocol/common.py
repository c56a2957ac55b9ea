"""Checks shared by the protocols that drive servo walls."""

from __future__ import annotations


def servo_walls_kept(scene, name: str) -> list:
    """A stage that ends with protocol ``name``'s criterion keeps a servo wall to control:
    [(key, message)] for the first stage that has removed them all (``check_scene``)."""
    servo = {k for k, (kind, p) in enumerate(scene.boundaries)
             if kind == "rigid_wall" and getattr(p, "servo", None) is not None}
    if not servo:
        return []
    for k, st in enumerate(scene.scenario.stages):
        servo -= set(st.remove_boundaries)
        if st.until_protocol and not servo:
            return [(("stages", k, "remove_boundaries"),
                     f"every servo wall is removed by stage {k}, which ends with the {name} "
                     "criterion: nothing would reach the target stress")]
    return []
