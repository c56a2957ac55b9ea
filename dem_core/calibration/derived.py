"""Derived ("calculated") parameters of the paper's calibration framework (section 4.1, Eq. 24-26).

The paper sorts the modelling parameters into three classes (Fig. 16):

* known (section 4.1.1): wall modulus ``E_w``, Poisson's ratios ``nu_c, nu_m, nu_w``, damping
  coefficient ``zeta``, densities ``rho_c, rho_m``;
* measured (section 4.1.2, calibrated in 4.2-4.4): moduli ``E_c, E_m``, bond stiffnesses
  ``kn_bar, kt_bar`` and the five friction coefficients;
* calculated (section 4.1.3): the eight values :func:`derive` returns, ``kr_c, kr_m, kr_cm, kr_cw,
  kr_mw`` and ``E_cm, E_cw, E_mw``, plus the mixed Poisson's ratios ``nu_cm, nu_cw, nu_mw`` they
  go through (not printed in Table 1).

:class:`MaterialParameters` holds the known and measured inputs (SI units), :func:`derive`
computes the rest, :func:`table1` gives the paper's inputs and :data:`TABLE1_PRINTED_DERIVED`
the derived values as Table 1 prints them.  ``demrun derive PARAMS.yaml [--json]`` is
:func:`main`.

Equations (subscripts 1, 2: the two materials of a contact; ``*``: a contact type)::

    kr_*  = (2 - nu_*) / (2 (1 - nu_*))                                        (Eq. 24)
    nu_12 = [nu_2 E_1 (1 + nu_2) + nu_1 E_2 (1 + nu_1)] / [E_1 (1 + nu_2) + E_2 (1 + nu_1)]  (Eq. 25)
    E_12  = 2 E_1 E_2 (2 - nu_12)(1 + nu_12) / [E_1 (2 - nu_2)(1 + nu_2) + E_2 (2 - nu_1)(1 + nu_1)]  (Eq. 26)

How they were reconstructed.  The text extraction of Eq. 24-26 is legible; each was checked
against the numbers of Table 1 and the text rather than taken on trust:

* Eq. 24 is Mindlin's ratio of the normal to the tangential stiffness of an elastic contact,
  ``k_n / k_t = (2 - nu) / (2 (1 - nu))``.  It gives ``kr_c = 1.1667`` for ``nu_c = 0.25`` and
  ``kr_m = 1.4615`` for ``nu_m = 0.48``, the printed 1.167 and 1.46 (section 4.1.3 quotes both).
  ``kr = 2 (1 + nu)`` (the ratio ``E / G``) would give 2.5 and 2.96 and is not the paper's.
  Eq. 24 is increasing in ``nu`` and maps ``(-1, 0.5)`` onto ``(0.75, 1.5)``; its inverse is
  ``nu = 2 (kr - 1) / (2 kr - 1)`` (:func:`poisson_ratio_from_stiffness_ratio`).
* Eq. 25 divided by ``E_1 E_2`` reads ``nu_12 = (w_1 nu_1 + w_2 nu_2) / (w_1 + w_2)`` with
  ``w_i = (1 + nu_i) / E_i = 1 / (2 G_i)``: a mean weighted by shear compliance, so the softer
  material dominates (``nu_cm = 0.4799`` is nearly the membrane's 0.48).  It is symmetric in
  1 and 2, and ``nu_11 = nu_1``.
* Eq. 26 divided by ``E_1 E_2`` reads ``(2 - nu_12)(1 + nu_12) / E_12 = [(2 - nu_1)(1 + nu_1) / E_1
  + (2 - nu_2)(1 + nu_2) / E_2] / 2``: the mean of the two bodies' compliances (springs in
  series, averaged), so ``E_11 = E_1`` and a rigid partner (``E_2 -> inf``) gives ``E_12 -> 2 E_1``.

The particle-wall convention (Eq. 10).  The contact stiffness follows from the modulus as
``k_n = pi E min(r, r')^2 / (r + r')`` between particles, ``k_n = pi E r`` against a wall.
For two equal particles ``k_n = pi E r / 2``: two bodies in series.  Against a rigid wall only
the particle deforms, so the physical stiffness is twice that, ``pi E_1 r``, i.e. Eq. 10's wall
branch with ``E = E_1``.  Eq. 26 is written in the particle-particle convention (a wall is a
mirror particle, ``r' = r``), which is why it returns about ``2 E_1`` for a very stiff wall.  A
wall contact's modulus in Eq. 10's convention is therefore Eq. 26's value halved::

    E_cw = E_12(E_c, E_w, nu_c, nu_w) / 2 = 3.962 GPa / 2 = 1.981 GPa   (Table 1: 1.98 GPa)
    E_mw = E_12(E_m, E_w, nu_m, nu_w) / 2 = 2.120 MPa / 2 = 1.060 MPa   (Table 1: 1.06 MPa)
    E_cm = E_12(E_c, E_m, nu_c, nu_m)     = 2.119 MPa                   (Table 1: 2.12 MPa)

The halving is not written in the paper; taking Eq. 26 literally for wall contacts would give
3.96 GPa and 2.12 MPa, twice Table 1.  The ``E_cw`` and ``E_mw`` returned here are what the
``linear_elastic`` contact model's ``effective_modulus`` expects for a wall contact (its
``k_n = pi E r``).  The stiffness ratios are not halved (a ratio of two stiffnesses).

Where the text and Table 1 disagree, Table 1 stands (its values are the ones the simulations
of section 5 used, and the derived ones are reproduced from them):

1. Section 4.4 quotes ``E_cm = 2.12 kPa``; Table 1 prints ``2.12e6 Pa`` and Eq. 26 gives
   2.119 MPa.  The text's unit is a slip.
2. Section 4.3 quotes ``mu_cm = 0.65, mu_c = 0.97`` (the sentence is cut off in the
   extraction); Table 1 has ``mu_c = 0.65, mu_cm = 0.97``: the two are swapped in the text.
3. Table 1 writes the membrane-membrane friction ``mu_mm``, the text ``mu_m``: one quantity.
4. Section 4.1.3 lists ``kr_m`` twice among the five stiffness ratios (the last is ``kr_mw``),
   and a few lines on lists the moduli as ``E_cm, E_cm, E_cw`` (the missing one is ``E_mw``).
5. Section 4.2 says ``E_mw`` and ``kr_mw`` follow "using Eq. (25) and (26), respectively":
   ``E_mw`` is Eq. 26 and ``kr_mw`` Eq. 24, both with the ``nu_mw`` of Eq. 25.
6. Section 4.1.1 speaks of "five known parameters" and lists seven.
7. Section 4.1.1 (d) says ``rho_m = 809 kg/m^3`` is "the real density", while section 3.3 says
   809 is the rubber's real 941 kg/m^3 reduced for the initial overlap of bonded particles.
8. Table 1 does not print the known ``E_w = 206 GPa, nu_c = 0.25, nu_m = 0.48, nu_w = 0.3``
   (section 4.1.1), which Eq. 24-26 need; they are taken from section 4.1.1.

The paper treats each material's modulus (steel's 206 GPa, the rubber's tensile-test 1.06 MPa)
directly as the effective modulus of its like-on-like contacts; so does this module.
"""

from __future__ import annotations

import argparse
import difflib
import json
import math
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import NamedTuple

from pydantic import BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, field_validator

from dem_core.errors import InputError

# ------------------------------------------------------------------ plausible ranges (SI)
MODULUS_RANGE = (1.0e4, 2.0e12)  # [Pa]: softer than a gel / stiffer than diamond are unit slips
BOND_STIFFNESS_RANGE = (1.0e4, 1.0e18)  # [Pa/m]
DENSITY_RANGE = (50.0, 30000.0)  # [kg/m^3]
FRICTION_MAX = 10.0  # [-]: a larger value is most likely an angle in degrees
PARTICLE_WALL_FACTOR = 0.5  # Eq. 26 (particle-particle convention) -> Eq. 10 wall convention


class ParameterError(InputError):
    """A PARAMS file cannot be used; the message names the file, line, field and fix."""


class MaterialParameters(BaseModel):
    """Known (section 4.1.1) and measured (section 4.1.2) parameters, SI units.

    Field order follows the paper: known first, then measured in Table 1's order.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    # known (section 4.1.1)
    wall_effective_modulus: float = Field(
        ..., description="E_w: effective modulus of the wall (steel plates) [Pa]; known, "
                         "sec. 4.1.1(a): 206e9")
    clast_poisson_ratio: float = Field(
        ..., description="nu_c: Poisson's ratio of the clast [-]; known, sec. 4.1.1(b): 0.25")
    membrane_poisson_ratio: float = Field(
        ..., description="nu_m: Poisson's ratio of the rubber membrane [-]; known, sec. 4.1.1(b): 0.48")
    wall_poisson_ratio: float = Field(
        ..., description="nu_w: Poisson's ratio of the wall [-]; known, sec. 4.1.1(a): 0.3")
    damping_coefficient: float = Field(
        ..., description="zeta: (local) damping coefficient [-]; known, sec. 4.1.1(c), Table 1: 0.5")
    clast_density: float = Field(
        ..., description="rho_c: density of the clast [kg/m^3]; known, sec. 4.1.1(d), Table 1: 2710")
    membrane_density: float = Field(
        ..., description="rho_m: density of the membrane particles [kg/m^3]; known, sec. 4.1.1(d), "
                         "Table 1: 809")
    # measured (sections 4.2-4.4)
    clast_effective_modulus: float = Field(
        ..., description="E_c: effective modulus of clast-clast contacts [Pa]; measured, sec. 4.4, "
                         "Table 1: 2.0e9")
    membrane_effective_modulus: float = Field(
        ..., description="E_m: effective modulus of membrane-membrane contacts [Pa]; measured, sec. 4.2, "
                         "Table 1: 1.06e6")
    bond_normal_stiffness: float = Field(
        ..., description="kn_bar: normal stiffness of the parallel bond [Pa/m] (Eq. 12); measured, "
                         "sec. 4.2, Table 1: 3.4e8")
    bond_tangential_stiffness: float = Field(
        ..., description="kt_bar: tangential stiffness of the parallel bond [Pa/m] (Eq. 13); measured, "
                         "sec. 4.2, Table 1: 2.4e8")
    clast_clast_friction_coefficient: float = Field(
        ..., description="mu_c: friction coefficient of clast-clast contacts [-]; measured, sec. 4.3, "
                         "Table 1: 0.65")
    clast_membrane_friction_coefficient: float = Field(
        ..., description="mu_cm: friction coefficient of clast-membrane contacts [-]; measured, "
                         "sec. 4.3, Table 1: 0.97")
    clast_wall_friction_coefficient: float = Field(
        ..., description="mu_cw: friction coefficient of clast-wall contacts [-]; measured, sec. 4.3, "
                         "Table 1: 0.43")
    membrane_membrane_friction_coefficient: float = Field(
        ..., description="mu_m (Table 1: mu_mm): friction coefficient of membrane-membrane contacts [-]; "
                         "measured, sec. 4.3, Table 1: 0.9")
    membrane_wall_friction_coefficient: float = Field(
        ..., description="mu_mw: friction coefficient of membrane-wall contacts [-]; measured, "
                         "sec. 4.3, Table 1: 0.64")

    @field_validator("*", mode="before")
    @classmethod
    def _number(cls, v, info: ValidationInfo):
        if isinstance(v, bool):
            raise ValueError(f"{info.field_name} must be a number, got {v!r}")
        return v

    @field_validator("wall_effective_modulus", "clast_effective_modulus", "membrane_effective_modulus")
    @classmethod
    def _modulus(cls, v: float, info: ValidationInfo) -> float:
        name, (lo, hi) = info.field_name, MODULUS_RANGE
        if not v > 0:
            raise ValueError(f"{name} must be > 0 [Pa], got {v:g}")
        if v < lo:
            unit, scale = ("MPa", 1e6) if name.startswith("membrane") else ("GPa", 1e9)
            other, oscale = ("GPa", 1e9) if unit == "MPa" else ("MPa", 1e6)
            raise ValueError(
                f"{name} = {v:g} Pa is below {lo:g} Pa, softer than any solid: moduli are in SI "
                f"units (Pa); if you meant {v:g} {unit} write {_sci(v * scale)}, if {v:g} {other} "
                f"write {_sci(v * oscale)}")
        if v > hi:
            raise ValueError(f"{name} = {v:g} Pa is above {hi:g} Pa, stiffer than diamond: check the "
                             "exponent (moduli are in Pa, e.g. 2.0e9 for 2 GPa)")
        return v

    @field_validator("clast_poisson_ratio", "membrane_poisson_ratio", "wall_poisson_ratio")
    @classmethod
    def _poisson(cls, v: float, info: ValidationInfo) -> float:
        if not -1.0 < v < 0.5:
            hint = f"; if {v:g} is in percent write {v / 100:g}" if 1.0 < v < 50.0 else ""
            raise ValueError(f"{info.field_name} = {v:g} is outside (-1, 0.5), the range of an "
                             f"isotropic elastic solid's Poisson's ratio{hint}")
        return v

    @field_validator("clast_density", "membrane_density")
    @classmethod
    def _density(cls, v: float, info: ValidationInfo) -> float:
        name, (lo, hi) = info.field_name, DENSITY_RANGE
        if not v > 0:
            raise ValueError(f"{name} must be > 0 [kg/m^3], got {v:g}")
        if v < lo:
            raise ValueError(f"{name} = {v:g} kg/m^3 is below {lo:g}: densities are in SI units; "
                             f"if you meant {v:g} g/cm^3 write {v * 1000:g}")
        if v > hi:
            raise ValueError(f"{name} = {v:g} kg/m^3 is above any solid's ({hi:g})")
        return v

    @field_validator("bond_normal_stiffness", "bond_tangential_stiffness")
    @classmethod
    def _bond_stiffness(cls, v: float, info: ValidationInfo) -> float:
        name, (lo, hi) = info.field_name, BOND_STIFFNESS_RANGE
        if not v > 0:
            raise ValueError(f"{name} must be > 0 [Pa/m], got {v:g}")
        if v < lo:
            raise ValueError(f"{name} = {v:g} Pa/m is below {lo:g} Pa/m: bond stiffnesses are stress "
                             f"per displacement in SI units; if you meant {v:g} MPa/m write "
                             f"{_sci(v * 1e6)}, if {v:g} GPa/m write {_sci(v * 1e9)}")
        if v > hi:
            raise ValueError(f"{name} = {v:g} Pa/m is above {hi:g} Pa/m: check the exponent")
        return v

    @field_validator("clast_clast_friction_coefficient", "clast_membrane_friction_coefficient",
                     "clast_wall_friction_coefficient", "membrane_membrane_friction_coefficient",
                     "membrane_wall_friction_coefficient")
    @classmethod
    def _friction(cls, v: float, info: ValidationInfo) -> float:
        name = info.field_name
        if v < 0:
            raise ValueError(f"{name} must be >= 0, got {v:g}")
        if v > FRICTION_MAX:
            hint = (f"; if {v:g} is a friction angle in degrees write tan({v:g} deg) = "
                    f"{math.tan(math.radians(v)):.4g}" if v < 90 else "")
            raise ValueError(f"{name} = {v:g} is above {FRICTION_MAX:g}, not a friction coefficient "
                             f"(mu = tan of the friction angle){hint}")
        return v

    @field_validator("damping_coefficient")
    @classmethod
    def _damping(cls, v: float, info: ValidationInfo) -> float:
        if not 0.0 <= v <= 1.0:
            hint = f"; if {v:g} is in percent write {v / 100:g}" if 1.0 < v <= 100.0 else ""
            raise ValueError(f"{info.field_name} = {v:g} is outside [0, 1]{hint}")
        return v


# ------------------------------------------------------------------ the equations
def stiffness_ratio(poisson_ratio: float) -> float:
    """kr = k_n / k_t [-] of a contact whose Poisson's ratio is ``poisson_ratio`` (Eq. 24)."""
    return (2.0 - poisson_ratio) / (2.0 * (1.0 - poisson_ratio))


def poisson_ratio_from_stiffness_ratio(kr: float) -> float:
    """The inverse of Eq. 24: nu = 2 (kr - 1) / (2 kr - 1); kr in (0.75, 1.5) <-> nu in (-1, 0.5)."""
    return 2.0 * (kr - 1.0) / (2.0 * kr - 1.0)


def mixed_poisson_ratio(modulus_1: float, modulus_2: float, poisson_1: float, poisson_2: float) -> float:
    """nu_12 [-] of a contact between materials 1 and 2 (Eq. 25); moduli [Pa]."""
    w1, w2 = modulus_2 * (1.0 + poisson_1), modulus_1 * (1.0 + poisson_2)
    return (poisson_1 * w1 + poisson_2 * w2) / (w1 + w2)


def mixed_effective_modulus(modulus_1: float, modulus_2: float, poisson_1: float, poisson_2: float) -> float:
    """E_12 [Pa] of a contact between materials 1 and 2 (Eq. 26), in the particle-particle
    convention of Eq. 10; halve it (:data:`PARTICLE_WALL_FACTOR`) for a particle-wall contact."""
    nu = mixed_poisson_ratio(modulus_1, modulus_2, poisson_1, poisson_2)
    return (2.0 * modulus_1 * modulus_2 * (2.0 - nu) * (1.0 + nu)
            / (modulus_1 * (2.0 - poisson_2) * (1.0 + poisson_2)
               + modulus_2 * (2.0 - poisson_1) * (1.0 + poisson_1)))


class Derived(NamedTuple):
    """One derived parameter: value [units], its units and the equation it comes from."""

    value: float
    units: str
    equation: str


DERIVED_DESCRIPTIONS: dict[str, str] = {
    "kr_c": "stiffness ratio of clast-clast contacts",
    "kr_m": "stiffness ratio of membrane-membrane contacts",
    "nu_cm": "Poisson's ratio of clast-membrane contacts",
    "nu_cw": "Poisson's ratio of clast-wall contacts",
    "nu_mw": "Poisson's ratio of membrane-wall contacts",
    "kr_cm": "stiffness ratio of clast-membrane contacts",
    "kr_cw": "stiffness ratio of clast-wall contacts",
    "kr_mw": "stiffness ratio of membrane-wall contacts",
    "E_cm": "effective modulus of clast-membrane contacts",
    "E_cw": "effective modulus of clast-wall contacts (Eq. 10 wall convention)",
    "E_mw": "effective modulus of membrane-wall contacts (Eq. 10 wall convention)",
}


def derive(params: MaterialParameters | Mapping) -> dict[str, Derived]:
    """Every calculated parameter of Table 1 (and the mixed Poisson's ratios behind them).

    Returns ``{symbol: Derived(value, units, equation)}`` in the order of computation:
    ``kr_c, kr_m`` (Eq. 24), ``nu_cm, nu_cw, nu_mw`` (Eq. 25), ``kr_cm, kr_cw, kr_mw`` (Eq. 24 of
    those), ``E_cm`` (Eq. 26), ``E_cw, E_mw`` (Eq. 26 halved: the wall convention of Eq. 10, see
    the module docstring).  ``params`` may be a mapping; it is validated first.
    """
    p = params if isinstance(params, MaterialParameters) else MaterialParameters.model_validate(params)
    ec, em, ew = p.clast_effective_modulus, p.membrane_effective_modulus, p.wall_effective_modulus
    nc, nm, nw = p.clast_poisson_ratio, p.membrane_poisson_ratio, p.wall_poisson_ratio
    nu_cm = mixed_poisson_ratio(ec, em, nc, nm)
    nu_cw = mixed_poisson_ratio(ec, ew, nc, nw)
    nu_mw = mixed_poisson_ratio(em, ew, nm, nw)
    half = PARTICLE_WALL_FACTOR
    return {
        "kr_c": Derived(stiffness_ratio(nc), "-", "Eq. 24 (nu_c)"),
        "kr_m": Derived(stiffness_ratio(nm), "-", "Eq. 24 (nu_m)"),
        "nu_cm": Derived(nu_cm, "-", "Eq. 25 (E_c, E_m, nu_c, nu_m)"),
        "nu_cw": Derived(nu_cw, "-", "Eq. 25 (E_c, E_w, nu_c, nu_w)"),
        "nu_mw": Derived(nu_mw, "-", "Eq. 25 (E_m, E_w, nu_m, nu_w)"),
        "kr_cm": Derived(stiffness_ratio(nu_cm), "-", "Eq. 24 (nu_cm)"),
        "kr_cw": Derived(stiffness_ratio(nu_cw), "-", "Eq. 24 (nu_cw)"),
        "kr_mw": Derived(stiffness_ratio(nu_mw), "-", "Eq. 24 (nu_mw)"),
        "E_cm": Derived(mixed_effective_modulus(ec, em, nc, nm), "Pa", "Eq. 26 (E_c, E_m, nu_cm)"),
        "E_cw": Derived(half * mixed_effective_modulus(ec, ew, nc, nw), "Pa",
                        "Eq. 26 (E_c, E_w, nu_cw) / 2, wall: Eq. 10"),
        "E_mw": Derived(half * mixed_effective_modulus(em, ew, nm, nw), "Pa",
                        "Eq. 26 (E_m, E_w, nu_mw) / 2, wall: Eq. 10"),
    }


# ------------------------------------------------------------------ the paper's values
def table1() -> MaterialParameters:
    """The paper's known (section 4.1.1) and measured (Table 1) inputs."""
    return MaterialParameters(
        wall_effective_modulus=206.0e9,
        clast_poisson_ratio=0.25,
        membrane_poisson_ratio=0.48,
        wall_poisson_ratio=0.3,
        damping_coefficient=0.5,
        clast_density=2710.0,
        membrane_density=809.0,
        clast_effective_modulus=2.0e9,
        membrane_effective_modulus=1.06e6,
        bond_normal_stiffness=3.4e8,
        bond_tangential_stiffness=2.4e8,
        clast_clast_friction_coefficient=0.65,
        clast_membrane_friction_coefficient=0.97,
        clast_wall_friction_coefficient=0.43,
        membrane_membrane_friction_coefficient=0.9,
        membrane_wall_friction_coefficient=0.64,
    )


#: The calculated values exactly as Table 1 prints them (the paper's printed text, SI units;
#: the number of digits is the printed precision).  For comparison, not for use.
TABLE1_PRINTED_DERIVED: dict[str, str] = {
    "E_cm": "2.12e6",
    "E_cw": "1.98e9",
    "E_mw": "1.06e6",
    "kr_c": "1.167",
    "kr_cm": "1.46",
    "kr_cw": "1.167",
    "kr_m": "1.46",
    "kr_mw": "1.46",
}


# ------------------------------------------------------------------ PARAMS files
def _sci(x: float) -> str:
    """``2e9`` -> ``'2.0e9'``, ``1.06e6`` -> ``'1.06e6'`` (as one would type it in a PARAMS file)."""
    mantissa, exponent = f"{x:.6e}".split("e")
    mantissa = mantissa.rstrip("0")
    return f"{mantissa}0e{int(exponent)}" if mantissa.endswith(".") else f"{mantissa}e{int(exponent)}"


def _mapping_lines(text: str, source: str) -> tuple[dict, dict[str, int]]:
    """Load a flat YAML mapping (the scenario loader's checks: safe subset, aliases and
    nesting capped, duplicate keys refused); returns (mapping, {key: 1-based line})."""
    from dem_core.scenario.loader import ScenarioError, load_text

    try:
        data, lines = load_text(text, source, what="PARAMS file")
    except ScenarioError as exc:
        extra = ("; it needs the keys: " + ", ".join(MaterialParameters.model_fields)
                 if "is empty" in str(exc) else "")
        raise ParameterError(str(exc) + extra) from None
    return data, {k[0]: v for k, v in lines.items() if len(k) == 1}


def _format_errors(err: ValidationError, lines: dict[str, int], source: str) -> str:
    fields = MaterialParameters.model_fields
    out = []
    for e in err.errors():
        key = str(e["loc"][0]) if e["loc"] else "(top level)"
        where = f"{source}:{lines[key]}" if key in lines else source
        if e["type"] == "extra_forbidden":
            close = difflib.get_close_matches(key, fields, n=1)
            msg = ("unknown key" + (f" (did you mean {close[0]!r}?)" if close else "")
                   + "; allowed keys: " + ", ".join(fields))
        elif e["type"] == "missing":
            msg = f"required key is missing; add '{key}: VALUE' ({fields[key].description})"
        else:
            msg = e["msg"].removeprefix("Value error, ")
            if e["type"].startswith(("float", "finite")):
                msg += f"; {key} is {fields[key].description}"
        out.append(f"{where}: {key}: {msg}")
    return "\n".join(out)


def load_parameters(path: str | Path) -> MaterialParameters:
    """Read and validate a PARAMS YAML file; raises :class:`ParameterError` naming the file,
    line, field and fix."""
    from dem_core.scenario.loader import ScenarioError, read_text_file
    from dem_core.scenario.models import number_problems

    p = Path(path)
    try:
        text = read_text_file(p, "PARAMS")
    except ScenarioError as exc:
        raise ParameterError(str(exc)) from None
    data, lines = _mapping_lines(text, str(p))
    bad = number_problems(MaterialParameters, data)
    if bad:
        raise ParameterError("\n".join(f"{p}:{lines.get(path[0], '?')}: {'.'.join(map(str, path))}: "
                                       f"{msg}" for path, msg in bad))
    try:
        return MaterialParameters.model_validate(data)
    except ValidationError as err:
        raise ParameterError(_format_errors(err, lines, str(p))) from None


# ------------------------------------------------------------------ demrun derive
def _table(derived: dict[str, Derived]) -> str:
    rows = [("name", "value", "units", "equation", "description")]
    rows += [(k, f"{d.value:.4g}", d.units, d.equation, DERIVED_DESCRIPTIONS[k]) for k, d in derived.items()]
    widths = [max(len(r[c]) for r in rows) for c in range(4)]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r[:4], widths, strict=True)) + "  " + r[4]
                     for r in rows)


def main(argv: list[str] | None = None) -> int:
    """``demrun derive PARAMS.yaml [--json]``: the derived parameters of a PARAMS file.

    Prints a table (name, value, units, equation, description), or with ``--json`` one JSON
    object ``{"source", "inputs", "derived": {name: {value, units, equation, description}}}``.
    Returns 0, or 2 on bad input (the message on stderr names the field and the fix).
    """
    from dem_core.argtypes import Formatter

    parser = argparse.ArgumentParser(
        prog="demrun derive", formatter_class=Formatter,
        description="Derived parameters (Eq. 24-26) of the paper's calibration from known and "
                    "measured ones (see scenarios/parameters/paper_table1.yaml).")
    parser.add_argument("params", metavar="PARAMS.yaml",
                        help="known and measured parameters (YAML, SI units)")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    try:
        args = parser.parse_args(sys.argv[1:] if argv is None else list(argv))
    except SystemExit as exc:  # --help (0) or a usage error (2), already printed
        return int(exc.code or 0)
    try:
        params = load_parameters(args.params)
    except ParameterError as exc:
        print(f"demrun derive: the parameters cannot be used:\n{exc}", file=sys.stderr)
        return 2
    derived = derive(params)
    if args.json:
        print(json.dumps({
            "source": str(args.params),
            "inputs": params.model_dump(),
            "derived": {k: {"value": d.value, "units": d.units, "equation": d.equation,
                            "description": DERIVED_DESCRIPTIONS[k]} for k, d in derived.items()},
        }, indent=2))
    else:
        print(f"derived parameters of {args.params} (Eq. 24-26; wall contacts in the Eq. 10 convention)")
        print(_table(derived))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
