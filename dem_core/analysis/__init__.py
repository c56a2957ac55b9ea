"""Micro analysis of a run's snapshots (the paper's section 5) and the viewer export.

``demrun analyze RUN_DIR...`` and ``demrun export RUN_DIR`` call these; from Python::

    from dem_core.analysis import analyze, read_snapshot
    runs = analyze("runs/triaxial")      # every pressure of a triaxial results folder
    runs[0]["series"]["coordination_number"]

Modules: :mod:`~dem_core.analysis.snapshot` (a snapshot file read back),
:mod:`~dem_core.analysis.micro` (the measures of one snapshot and their conventions),
:mod:`~dem_core.analysis.run` (one time series per measure, ``analysis.h5``),
:mod:`~dem_core.analysis.figures` (Figs. 21, 24-27), :mod:`~dem_core.analysis.export`
(VTU/XDMF for ParaView and OVITO).
"""

from __future__ import annotations

from pathlib import Path

from dem_core.analysis.run import analyze_run, run_dirs
from dem_core.analysis.snapshot import AnalysisError, Snapshot, read_snapshot, snapshot_files

__all__ = ["AnalysisError", "Snapshot", "analyze", "analyze_run", "read_snapshot",
           "run_dirs", "snapshot_files"]


def analyze(*targets: str | Path, figures: bool = True, **options) -> list[dict]:
    """Analyse every run of ``targets`` (run folders, or folders of runs such as a
    triaxial's pressures; :func:`run_dirs`), each writing its ``analysis.h5``; with
    ``figures``, the PNGs of Figs. 21, 24-27 (one curve per run) go into the first
    target.  ``options``: those of :func:`analyze_run`.  Returns one dict per run."""
    if not targets:
        raise AnalysisError("give at least one run folder")
    dirs = [d for t in targets for d in run_dirs(t)]
    runs = [analyze_run(d, **options) for d in dirs]
    if figures:
        from dem_core.analysis.figures import write_figures

        runs[0]["figures"] = write_figures(runs, Path(targets[0]))
    return runs
