"""The package's pytest plugin (entry point pytest11): the README's example runs as
written, and the fixtures say clearly what is wrong."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def readme_example() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    m = re.search(r"<!-- pytest-example -->\n```python\n(.*?)```", text, re.S)
    assert m, "the README lost its pytest example"
    return m.group(1)


def test_the_readme_example_runs_as_written(tmp_path):
    """Saved beside a copy of the shipped scenarios, collected by pytest through the
    installed entry point (nothing imported by hand)."""
    code = readme_example()
    assert len(code.strip().splitlines()) <= 10
    (tmp_path / "test_mine.py").write_text(code)
    subprocess.run([sys.executable, "-m", "dem_core.cli", "examples", str(tmp_path / "scenarios")],
                   check=True, capture_output=True)
    res = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                          "-n", "0", "test_mine.py"], cwd=tmp_path, capture_output=True,
                         text=True, timeout=600)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "2 passed" in res.stdout


def test_dem_run_takes_dicts_and_lists_and_names_a_bad_key(dem_run, dem_example):
    from dem_core.errors import InputError

    path = dem_example("two_sphere_impact.yaml")
    a = dem_run(path, {"stages.0.time": 5e-4})
    b = dem_run(path, ["stages.0.time=5e-4"])
    assert a.ok and b.ok and a.value("final_time") == b.value("final_time")
    assert a.units("final_time") == "s"
    with pytest.raises(KeyError, match="no result 'peak_q'.*final_time"):
        a.value("peak_q")
    with pytest.raises(InputError, match="stages.0.tme"):
        dem_run(path, {"stages.0.tme": 1.0})
    with pytest.raises(FileNotFoundError, match="no_such.yaml"):
        dem_run("no_such.yaml")
