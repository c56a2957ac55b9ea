"""The on-disk kernel cache's key: every source a compiled kernel can depend on, and
nothing else (an edit of the CLI keeps the compiled kernels; an edit of a constant that a
kernel module imports starts a fresh cache)."""

from __future__ import annotations

from pathlib import Path

from dem_core import config


def _tree(tmp_path: Path) -> Path:
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "consts.py").write_text("N = 7\n")
    (pkg / "sub" / "helpers.py").write_text("from ..consts import N\n\ndef twice(x):\n    return 2 * x\n")
    (pkg / "kernels.py").write_text(
        "import numba\nfrom pkg.sub.helpers import twice\n\n@numba.njit\ndef k(x):\n    return twice(x)\n")
    (pkg / "lazy.py").write_text(
        "from pkg.config import jit\n\ndef f():\n    from pkg import report\n\n@jit\ndef g():\n    return 1\n")
    (pkg / "report.py").write_text("TEXT = 'numba is named here, not imported'\n")
    (pkg / "cli.py").write_text("'''jit and numba in a docstring'''\nimport pkg.kernels\n")
    (pkg / "config.py").write_text("def jit(f):\n    return f\n")
    return pkg


def test_kernel_sources_follow_the_imports_of_kernel_modules(tmp_path):
    pkg = _tree(tmp_path)
    got = {str(p.relative_to(pkg)) for p in config.kernel_sources([pkg])}
    assert got == {"__init__.py", "kernels.py", "sub/__init__.py", "sub/helpers.py", "consts.py",
                   "lazy.py", "config.py", "report.py"}  # cli.py imports a kernel module: not one


def test_the_shipped_cache_key_covers_the_kernels_and_not_the_command_line():
    here = Path(config.__file__).resolve().parent
    names = {p.relative_to(here.parent).as_posix() for p in config.kernel_sources([here])}
    assert {"dem_core/kernels/integrate.py", "dem_core/kernels/neighbors.py", "dem_core/timestep.py",
            "dem_core/simulation.py", "dem_core/state.py", "dem_core/config.py"} <= names
    assert not names & {"dem_core/cli.py", "dem_core/study.py", "dem_core/scenario/run.py",
                        "dem_core/runner.py"}
