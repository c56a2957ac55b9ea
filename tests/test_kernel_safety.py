"""No kernel reads or writes outside its arrays, whatever the input: every kernel family
runs on hostile inputs (NaN, infinite and 1e300 m positions, coincident particles,
degenerate walls, triangles and meshes) in a subprocess that must exit cleanly
(tests/data/hostile_kernels.py checks sentinels past every output it can), work split
in one and two chunks, on one numba thread.  Behind -m slow, the same on one and two
threads with numba's bounds checking switched on for every kernel (any index outside an
array raises there) and a cache of its own."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parent / "data" / "hostile_kernels.py"


def _run(env_extra: dict, timeout: float) -> subprocess.CompletedProcess:
    env = {**os.environ, **env_extra}
    return subprocess.run([sys.executable, str(SCRIPT)], capture_output=True, text=True,
                          timeout=timeout, env=env)


def test_every_kernel_family_survives_hostile_input():
    out = _run({}, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip().startswith("ok "), out.stdout


@pytest.mark.slow
def test_no_kernel_indexes_out_of_bounds_with_bounds_checking_on(tmp_path):
    out = _run({"NUMBA_BOUNDSCHECK": "1", "DEM_HOSTILE_PARALLEL": "1",
                "NUMBA_CACHE_DIR": str(tmp_path / "cache")}, timeout=3000)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "IndexError" not in out.stderr
    assert out.stdout.strip().startswith("ok "), out.stdout
