"""Types a plugin's ``Params`` use for what refers to the rest of the scene.

* :data:`Group`: a material group, written in YAML by its name (``group: steel``) or its
  index; the core checks it is declared under the scenario's ``groups`` and hands the
  plugin its index (an ``int``).
* :data:`BoundaryRef`: the index of another entry of the scenario's ``boundaries`` (a
  membrane's plates); the core checks that it exists, is not the entry itself, and is
  not removed by a stage while the entry that refers to it still acts.

Declaring a field with these types is what makes the core treat it as a reference (no
naming rule is needed)::

    from dem_core.params import Group, BoundaryRef

    class Params(BaseModel):
        group: Group = 0
        top_plate: BoundaryRef | None = None
"""

from __future__ import annotations

import typing
from typing import Annotated


class GroupMarker:
    """Marks a field as a material-group reference (see the module doc)."""

    def __repr__(self) -> str:
        return "Group"


class BoundaryMarker:
    """Marks a field as a reference to another boundaries entry (see the module doc)."""

    def __repr__(self) -> str:
        return "BoundaryRef"


Group = Annotated[int | str, GroupMarker()]
BoundaryRef = Annotated[int, BoundaryMarker()]


def _marker(annotation, kind) -> bool:
    """True when ``annotation`` (possibly Optional) carries a marker of ``kind``."""
    if typing.get_origin(annotation) is Annotated:
        return any(isinstance(m, kind) for m in typing.get_args(annotation)[1:])
    if typing.get_origin(annotation) in (typing.Union, __import__("types").UnionType):
        return any(_marker(a, kind) for a in typing.get_args(annotation))
    return False


def reference_fields(model) -> dict[str, str]:
    """{field name: 'group' | 'boundary'} of a pydantic model's reference fields."""
    out = {}
    for name, f in model.model_fields.items():
        ann = f.annotation
        meta = list(f.metadata)
        if any(isinstance(m, GroupMarker) for m in meta) or _marker(ann, GroupMarker):
            out[name] = "group"
        elif any(isinstance(m, BoundaryMarker) for m in meta) or _marker(ann, BoundaryMarker):
            out[name] = "boundary"
    return out
