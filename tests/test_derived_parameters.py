"""Derived parameters of the calibration (issue 6, item 2): Eq. 24-26 reproduce every calculated
value of Table 1 from its inputs; ``demrun derive`` on the shipped PARAMS file; bad inputs.

Tolerance: half a unit of the last digit Table 1 prints (``2.12e6`` -> 5e3 Pa, ``1.167`` ->
5e-4), i.e. the computed value must round to the printed one; nothing is widened.
"""

from __future__ import annotations

import json
from decimal import Decimal
from pathlib import Path

import numpy as np
import pytest
import yaml
from pydantic import ValidationError

from dem_core.calibration.derived import (
    TABLE1_PRINTED_DERIVED,
    MaterialParameters,
    derive,
    main,
    mixed_effective_modulus,
    mixed_poisson_ratio,
    poisson_ratio_from_stiffness_ratio,
    stiffness_ratio,
    table1,
)

ROOT = Path(__file__).resolve().parents[1]
PARAMS = ROOT / "scenarios" / "parameters" / "paper_table1.yaml"
# section 4.1.3: the eight calculated parameters of Table 1
CALCULATED = {"E_cm", "E_cw", "E_mw", "kr_c", "kr_m", "kr_cm", "kr_cw", "kr_mw"}


def half_unit(printed: str) -> float:
    """Half a unit of the last printed digit of ``printed`` (``'2.12e6'`` -> 5e3)."""
    return 0.5 * 10.0 ** Decimal(printed).as_tuple().exponent


# ---------------------------------------------------------------- Table 1 reproduced
def test_the_printed_constant_covers_every_calculated_parameter():
    assert set(TABLE1_PRINTED_DERIVED) == CALCULATED
    assert CALCULATED <= set(derive(table1()))


@pytest.mark.parametrize("name", sorted(TABLE1_PRINTED_DERIVED))
def test_table1_derived_value_to_printed_precision(name):
    printed = TABLE1_PRINTED_DERIVED[name]
    value = derive(table1())[name].value
    assert abs(value - float(printed)) <= half_unit(printed), (name, value, printed)


def test_half_unit_helper():
    assert half_unit("2.12e6") == pytest.approx(5e3)
    assert half_unit("1.98e9") == pytest.approx(5e6)
    assert half_unit("1.167") == pytest.approx(5e-4)
    assert half_unit("1.46") == pytest.approx(5e-3)


def test_headline_values():
    d = derive(table1())
    assert round(d["E_cw"].value / 1e9, 2) == 1.98 and d["E_cw"].units == "Pa"
    assert round(d["E_mw"].value / 1e6, 2) == 1.06
    assert round(d["E_cm"].value / 1e6, 2) == 2.12  # MPa: section 4.4's "2.12 kPa" is a slip
    assert round(d["kr_c"].value, 3) == 1.167 and round(d["kr_m"].value, 2) == 1.46
    for name in ("kr_c", "kr_m", "kr_cm", "kr_cw", "kr_mw"):
        assert "Eq. 24" in d[name].equation and d[name].units == "-"
    for name in ("nu_cm", "nu_cw", "nu_mw"):
        assert "Eq. 25" in d[name].equation
    for name in ("E_cm", "E_cw", "E_mw"):
        assert "Eq. 26" in d[name].equation


def test_wall_contacts_take_half_of_eq26():
    """Eq. 26 literally gives twice Table 1 for wall contacts (the Eq. 10 convention halves
    it) and Table 1 itself for the clast-membrane contact."""
    p, d = table1(), derive(table1())
    e_cw = mixed_effective_modulus(p.clast_effective_modulus, p.wall_effective_modulus,
                                   p.clast_poisson_ratio, p.wall_poisson_ratio)
    e_mw = mixed_effective_modulus(p.membrane_effective_modulus, p.wall_effective_modulus,
                                   p.membrane_poisson_ratio, p.wall_poisson_ratio)
    assert d["E_cw"].value == pytest.approx(e_cw / 2, rel=1e-15)
    assert d["E_mw"].value == pytest.approx(e_mw / 2, rel=1e-15)
    # unhalved, the wall values would miss Table 1 by far more than the printed precision
    assert abs(e_cw - 1.98e9) > 100 * half_unit("1.98e9")
    assert abs(e_mw - 1.06e6) > 100 * half_unit("1.06e6")


def test_shipped_params_file_is_table1():
    assert MaterialParameters.model_validate(yaml.safe_load(PARAMS.read_text())) == table1()


# ---------------------------------------------------------------- the equations
NU = np.linspace(-0.99, 0.49, 75)


@pytest.mark.parametrize("nu", NU)
def test_stiffness_ratio_round_trip(nu):
    kr = stiffness_ratio(nu)
    assert 0.75 < kr < 1.5
    assert poisson_ratio_from_stiffness_ratio(kr) == pytest.approx(nu, abs=1e-12)
    assert stiffness_ratio(poisson_ratio_from_stiffness_ratio(kr)) == pytest.approx(kr, rel=1e-12)


def test_derive_with_nu_from_kr_gives_back_kr():
    base = table1().model_dump()
    for kr_c, kr_m in [(1.167, 1.46), (1.0, 1.2), (0.8, 1.49)]:
        p = {**base, "clast_poisson_ratio": poisson_ratio_from_stiffness_ratio(kr_c),
             "membrane_poisson_ratio": poisson_ratio_from_stiffness_ratio(kr_m)}
        d = derive(p)
        assert d["kr_c"].value == pytest.approx(kr_c, rel=1e-12)
        assert d["kr_m"].value == pytest.approx(kr_m, rel=1e-12)


def test_eq24_gives_the_quoted_ratios():
    assert stiffness_ratio(0.25) == pytest.approx(7 / 6)  # 1.167 (section 4.1.3)
    assert stiffness_ratio(0.48) == pytest.approx(1.52 / 1.04)  # 1.46


@pytest.mark.parametrize("e1,e2,n1,n2", [(2e9, 1.06e6, 0.25, 0.48), (2e9, 206e9, 0.25, 0.3),
                                         (1.06e6, 206e9, 0.48, 0.3), (5e7, 3e8, -0.5, 0.1)])
def test_mixing_rules_are_symmetric_and_bounded(e1, e2, n1, n2):
    assert mixed_poisson_ratio(e1, e2, n1, n2) == pytest.approx(
        mixed_poisson_ratio(e2, e1, n2, n1), rel=1e-14)
    assert mixed_effective_modulus(e1, e2, n1, n2) == pytest.approx(
        mixed_effective_modulus(e2, e1, n2, n1), rel=1e-14)
    assert min(n1, n2) <= mixed_poisson_ratio(e1, e2, n1, n2) <= max(n1, n2)


@pytest.mark.parametrize("e,nu", [(2e9, 0.25), (1.06e6, 0.48), (206e9, 0.3), (1e5, -0.9)])
def test_like_on_like_contact_keeps_the_material_values(e, nu):
    assert mixed_poisson_ratio(e, e, nu, nu) == pytest.approx(nu, rel=1e-14)
    assert mixed_effective_modulus(e, e, nu, nu) == pytest.approx(e, rel=1e-14)


def test_rigid_wall_limit_is_twice_the_particle_modulus():
    """A rigid partner adds no compliance: Eq. 26 -> 2 E_1, halved (Eq. 10 wall) -> E_1."""
    for e1, n1 in [(2e9, 0.25), (1.06e6, 0.48)]:
        assert mixed_effective_modulus(e1, 1e30, n1, 0.3) == pytest.approx(2 * e1, rel=1e-9)


def test_derive_validates_a_mapping():
    bad = {**table1().model_dump(), "wall_poisson_ratio": 0.7}
    with pytest.raises(ValidationError, match="wall_poisson_ratio"):
        derive(bad)


# ---------------------------------------------------------------- demrun derive
def test_cli_table(capsys):
    assert main([str(PARAMS)]) == 0
    out = capsys.readouterr().out
    lines = {ln.split()[0]: ln.split() for ln in out.splitlines()[2:]}
    d = derive(table1())
    assert set(lines) == set(d)
    for name, cols in lines.items():
        assert float(cols[1]) == pytest.approx(d[name].value, rel=1e-3)
        assert cols[2] == d[name].units and cols[3:5] == ["Eq.", d[name].equation.split()[1]]


def test_cli_json(capsys):
    assert main([str(PARAMS), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["inputs"] == table1().model_dump()
    d = derive(table1())
    assert set(doc["derived"]) == set(d)
    for name, entry in doc["derived"].items():
        assert entry["value"] == d[name].value and entry["units"] == d[name].units
        assert entry["equation"] == d[name].equation and entry["description"]
    for name, printed in TABLE1_PRINTED_DERIVED.items():
        assert abs(doc["derived"][name]["value"] - float(printed)) <= half_unit(printed)


def _write(tmp_path, edit) -> Path:
    data = table1().model_dump()
    edit(data)
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _set(key, value):
    return lambda d: d.__setitem__(key, value)


def _rename(old, new):
    return lambda d: d.__setitem__(new, d.pop(old))


# (id, edit, words the message must contain)
BAD = [
    ("unknown_key", _rename("clast_effective_modulus", "clast_effective_modulos"),
     ["clast_effective_modulos", "unknown key", "did you mean 'clast_effective_modulus'", "allowed keys"]),
    ("extra_key", _set("wall_young_modulus", 206e9), ["wall_young_modulus", "unknown key",
                                                     "wall_effective_modulus"]),
    ("modulus_in_gpa", _set("clast_effective_modulus", 2.0),
     ["clast_effective_modulus", "SI units (Pa)", "2 GPa write 2.0e9"]),
    ("membrane_modulus_in_mpa", _set("membrane_effective_modulus", 1.06),
     ["membrane_effective_modulus", "1.06 MPa write 1.06e6"]),
    ("wall_modulus_in_gpa", _set("wall_effective_modulus", 206), ["wall_effective_modulus", "2.06e11"]),
    ("modulus_negative", _set("clast_effective_modulus", -2e9), ["clast_effective_modulus", "> 0"]),
    ("modulus_too_large", _set("wall_effective_modulus", 206e15), ["wall_effective_modulus", "exponent"]),
    ("nu_half", _set("membrane_poisson_ratio", 0.5), ["membrane_poisson_ratio", "(-1, 0.5)"]),
    ("nu_below_minus_one", _set("clast_poisson_ratio", -1.2), ["clast_poisson_ratio", "(-1, 0.5)"]),
    ("nu_in_percent", _set("clast_poisson_ratio", 25), ["clast_poisson_ratio", "percent write 0.25"]),
    ("missing_field", lambda d: d.pop("wall_poisson_ratio"),
     ["wall_poisson_ratio", "required key is missing", "add 'wall_poisson_ratio: VALUE'", "nu_w"]),
    ("density_in_g_cm3", _set("clast_density", 2.71), ["clast_density", "g/cm^3 write 2710"]),
    ("friction_in_degrees", _set("clast_wall_friction_coefficient", 23.3),
     ["clast_wall_friction_coefficient", "degrees", "0.4307"]),
    ("friction_negative", _set("clast_clast_friction_coefficient", -0.1),
     ["clast_clast_friction_coefficient", ">= 0"]),
    ("bond_stiffness_in_mpa", _set("bond_normal_stiffness", 340.0), ["bond_normal_stiffness", "3.4e8"]),
    ("damping_in_percent", _set("damping_coefficient", 50), ["damping_coefficient", "write 0.5"]),
    ("not_a_number", _set("clast_density", "heavy"), ["clast_density", "valid number", "kg/m^3"]),
    ("null", _set("clast_density", None), ["clast_density", "valid number"]),
    ("boolean", _set("wall_poisson_ratio", True), ["wall_poisson_ratio", "must be a number"]),
]


@pytest.mark.parametrize("case,edit,words", BAD, ids=[b[0] for b in BAD])
def test_cli_bad_input(tmp_path, capsys, case, edit, words):
    path = _write(tmp_path, edit)
    assert main([str(path)]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and "Traceback" not in cap.err
    assert f"{path}:" in cap.err
    for w in words:
        assert w in cap.err, (w, cap.err)


def test_cli_names_the_line(tmp_path, capsys):
    text = PARAMS.read_text().replace("clast_poisson_ratio: 0.25", "clast_poisson_ratio: 0.65")
    path = tmp_path / "p.yaml"
    path.write_text(text)
    line = next(k for k, ln in enumerate(text.splitlines(), 1) if ln.startswith("clast_poisson_ratio"))
    assert main([str(path)]) == 2
    assert f"{path}:{line}: clast_poisson_ratio:" in capsys.readouterr().err


@pytest.mark.parametrize("text,words", [
    ("", ["empty", "wall_effective_modulus"]),
    ("- 1\n- 2\n", ["mapping"]),
    ("clast_density: [1\n", ["not valid YAML"]),
    ("clast_density: !!python/object/apply:os.getcwd []\n", ["not valid YAML"]),
    ("clast_density: 2710\nclast_density: 2710\n", ["appears twice"]),
])
def test_cli_bad_files(tmp_path, capsys, text, words):
    path = tmp_path / "p.yaml"
    path.write_text(text)
    assert main([str(path)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    for w in words:
        assert w in err


def test_cli_missing_file_and_usage(tmp_path, capsys):
    assert main([str(tmp_path / "nope.yaml")]) == 2
    assert "no such PARAMS file" in capsys.readouterr().err
    assert main([]) == 2
    assert main(["--help"]) == 0
    assert "PARAMS.yaml" in capsys.readouterr().out


def test_numbers_written_without_a_dot_are_read(tmp_path, capsys):
    """YAML 1.1 reads ``2e9`` as text; it is still taken as the number 2e9."""
    text = PARAMS.read_text().replace("2.0e9", "2e9")
    path = tmp_path / "p.yaml"
    path.write_text(text)
    assert main([str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["inputs"]["clast_effective_modulus"] == 2e9
