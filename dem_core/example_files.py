"""``demrun examples DIR``: copy the shipped scenarios, templates, parameter and
calibration files into a folder of the user's, ready to run or edit.

They are installed with the package (``dem_core/examples``, the repository's
``scenarios/`` folder), so this works from a wheel as from a clone.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from importlib import resources
from pathlib import Path

from dem_core.argtypes import Formatter
from dem_core.errors import InputError


def examples_root() -> Path:
    """The installed examples folder."""
    root = Path(str(resources.files("dem_core") / "examples"))
    if not (root / "two_sphere_impact.yaml").is_file():  # pragma: no cover - broken install
        raise InputError(f"{root}: the shipped examples are missing from this installation; "
                         "reinstall dem-geomech")
    return root


def copy_examples(dest: str | Path, overwrite: bool = False) -> list[Path]:
    """Copy every example file into ``dest`` (keeping the sub-folders); returns the paths
    written.  Existing files are kept unless ``overwrite``."""
    from dem_core.io.paths import check_output_folder

    root = examples_root()
    dest = check_output_folder(dest, "DIR")
    files = sorted(p for p in root.rglob("*") if p.is_file() and "__pycache__" not in p.parts
                   and p.suffix in (".yaml", ".h5", ".txt", ".csv"))
    clash = [dest / p.relative_to(root) for p in files if (dest / p.relative_to(root)).exists()]
    if clash and not overwrite:
        raise InputError(f"{dest}: {len(clash)} of the example files exist there already (e.g. "
                         f"{clash[0]}); choose another folder, or pass --overwrite")
    out = []
    try:
        for p in files:
            target = dest / p.relative_to(root)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(p, target)
            out.append(target)
    except OSError as exc:
        raise InputError(f"{dest}: the examples cannot be written there ({exc.strerror or exc}); "
                         "choose another folder") from None
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="demrun examples", formatter_class=Formatter,
        description="Copy the shipped scenarios (YAML), clump templates, the paper's Table 1 "
                    "parameters and the calibration file into DIR, e.g.\n"
                    "  demrun examples my_runs && demrun my_runs/two_sphere_impact.yaml")
    ap.add_argument("dir", metavar="DIR", help="folder to copy into (made if missing)")
    ap.add_argument("--overwrite", action="store_true", help="replace files that exist there")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    written = copy_examples(args.dir, args.overwrite)
    scenarios = [p for p in written if p.suffix == ".yaml" and p.parent == Path(args.dir)]
    print(f"copied {len(written)} files into {args.dir}: {len(scenarios)} scenarios "
          f"({', '.join(p.name for p in scenarios)}), templates/, sliding/, calibration/, "
          "parameters/")
    print(f"run one with: demrun {Path(args.dir) / 'two_sphere_impact.yaml'}")
    return 0
