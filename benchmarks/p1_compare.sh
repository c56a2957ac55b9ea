#!/usr/bin/env bash
# P1 speed bar: ours against LAMMPS and LIGGGHTS in one session, interleaved, 3 rounds.
# Usage: benchmarks/p1_compare.sh N [ROUNDS]   (needs: apt-get install lammps liggghts)
# Prints one line per run and the medians and ratios at the end.
set -u
here=$(cd "$(dirname "$0")" && pwd)
shared=${DEM_SHARED:-$here/../../shared}
N=${1:-8000}; rounds=${2:-3}
py=${PYTHON:-$here/../.venv/bin/python}
log=$(mktemp -t p1cmp.XXXXXX)
for r in $(seq "$rounds"); do
  for code in ours lammps liggghts; do
    if [ "$code" = ours ]; then
      v=$("$py" "$here/p1_gravity_packing.py" --n "$N" --threads 1 | tail -1)
    else
      v=$(bash "$shared/benchmarks/run_reference.sh" "$code" "$N" 2>/dev/null | tail -1)
    fi
    echo "$code round=$r $v" | tee -a "$log"
  done
done
python3 - "$log" <<'PY'
import sys, statistics as s
rates = {}
for line in open(sys.argv[1]):
    code, _, v = line.split()
    rates.setdefault(code, []).append(float(v.split("=")[1]))
med = {k: s.median(v) for k, v in rates.items()}
for k, v in med.items():
    print(f"median {k}: {v:.4g} particle-steps/s")
print(f"ratio ours/lammps = {med['ours'] / med['lammps']:.3f}")
print(f"ratio ours/liggghts = {med['ours'] / med['liggghts']:.3f}")
PY
