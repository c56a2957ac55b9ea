"""A pytest plugin, installed with the package (entry point ``pytest11``): scenario runs
as test fixtures, so that a test is a scenario file, parameters and assertions on its
``/results``::

    import pytest

    @pytest.mark.parametrize("mu", [0.3, 0.6])
    def test_a_deposition_settles(dem_run, mu):
        r = dem_run("scenarios/gravity_deposition.yaml",
                    {"contacts.0.params.friction_coefficient": mu, "stages.0.time": 0.05})
        assert r.ok
        assert r.value("final_contacts") > 100

Fixtures:

* ``dem_run(scenario, overrides=None, **options) -> RunResult``: runs the scenario
  through :func:`dem_core.runner.run_scenario` in a fresh folder under the test's
  ``tmp_path`` (no progress bar; the run's lines go to the captured output).
  ``overrides``: a dict ``{key.path: value}`` (values written as YAML) or a list of
  ``"key.path=value"`` strings; a relative scenario path is taken from the current
  folder, else from the test file's folder, else among the shipped examples
  (``demrun examples``).  Bad input raises :class:`dem_core.errors.InputError` naming
  the key and the fix, as the command line says it.
* ``dem_example(name) -> Path``: a shipped example scenario (e.g. ``"tensile.yaml"``).

:class:`~dem_core.runner.RunResult` gives ``ok``, ``status``, ``value(name)``,
``units(name)``, ``series(name)`` (a time-series column from ``results.h5``) and
``path``.
"""

from __future__ import annotations

from pathlib import Path

import pytest


def _overrides(overrides) -> list[str]:
    import yaml

    if overrides is None:
        return []
    if isinstance(overrides, dict):
        out = []
        for key, value in overrides.items():
            text = value if isinstance(value, str) else yaml.safe_dump(
                value, default_flow_style=True, width=10**9).strip()
            text = text.removesuffix("\n...").strip()
            out.append(f"{key}={text}")
        return out
    return [str(o) for o in overrides]


def _resolve(scenario, test_dir: Path) -> Path:
    from dem_core.example_files import examples_root

    p = Path(scenario)
    if p.is_absolute() or p.exists():
        return p
    for base in (test_dir, examples_root()):
        if (base / p).exists():
            return base / p
    raise FileNotFoundError(f"{scenario}: no such scenario here ({Path.cwd()}), beside the test "
                            f"({test_dir}) or among the shipped examples ({examples_root()})")


@pytest.fixture
def dem_example():
    """``dem_example(name)``: the path of a shipped example scenario."""
    from dem_core.example_files import examples_root

    def get(name: str) -> Path:
        p = examples_root() / name
        if not p.is_file():
            raise FileNotFoundError(f"{name}: not a shipped example (see demrun examples)")
        return p

    return get


@pytest.fixture
def dem_run(tmp_path, request):
    """``dem_run(scenario, overrides=None, **options)``: run a scenario, return its
    :class:`~dem_core.runner.RunResult` (see the module doc)."""
    from dem_core.runner import run_scenario

    counter = iter(range(10**6))
    test_dir = Path(str(request.node.fspath)).parent

    def run(scenario, overrides=None, **options):
        path = _resolve(scenario, test_dir)
        out = tmp_path / f"dem_run_{next(counter):02d}_{path.stem}"
        options.setdefault("progress", False)
        return run_scenario(path, out=out, overrides=_overrides(overrides), **options)

    return run
