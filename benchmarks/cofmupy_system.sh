#!/usr/bin/env bash
# CoFmuPy 1.0 runs trainbridge's FMU system; the results are compared with the coupled solver.
#
#   benchmarks/cofmupy_system.sh                       # scratch folder in /tmp, the two cases below
#   benchmarks/cofmupy_system.sh WORKDIR [SCENARIO...]  # keep (and reuse) WORKDIR/venv
#
# CoFmuPy pins fmpy 0.3.20 and pythonfmu 0.6.3, so it gets its own venv (WORKDIR/venv, only
# `pip install cofmupy==1.0.0`); the project's environment is never touched. For each scenario:
#   1. `trainbridge fmus build SCENARIO` (project environment) writes the FMUs and system.ssp;
#   2. `trainbridge run SCENARIO --method coupled` writes the reference history.csv;
#   3. benchmarks/cofmupy_run.py (CoFmuPy's venv) converts the SSP into CoFmuPy's JSON
#      configuration (benchmarks/ssp_to_cofmupy.py), runs it with CoFmuPy's iteration settings as
#      they are (at most 10 passes, absolute tolerance 1e-3 on every connection, no relaxation)
#      and prints the peak-deflection error, the contact-force error relative to each wheel's
#      dynamic range and the iterations.
# The main run is Gauss-Seidel with the bridge first, iterative; COFMUPY_VARIANTS=all (default)
# adds vehicles first, Jacobi, and a single pass (iterative = false) for comparison;
# COFMUPY_VARIANTS=main runs only the main one. Prints a Markdown table at the end.
#
# Environment: PYTHON (for the venv, default python3), TRAINBRIDGE (default trainbridge).
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
work=${1:-$(mktemp -d -t trainbridge-cofmupy.XXXXXX)}
shift $(( $# > 0 ? 1 : 0 ))
if [ "$#" -gt 0 ]; then
    scenarios=("$@")
else
    scenarios=("$here/tests/data/master/sprung.toml" "$here/tests/data/master/locomotive_beam.toml")
fi
python=${PYTHON:-python3}
trainbridge=${TRAINBRIDGE:-trainbridge}
mkdir -p "$work"
work=$(cd "$work" && pwd)
venv="$work/venv"

if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c 'import cofmupy' 2>/dev/null; then
    echo "creating CoFmuPy's venv in $venv"
    "$python" -m venv "$venv"
    "$venv/bin/python" -m pip install -q --disable-pip-version-check "cofmupy==1.0.0"
fi
"$venv/bin/python" -c 'import importlib.metadata as m
print("CoFmuPy", m.version("cofmupy"), "fmpy", m.version("fmpy"), "pythonfmu (host)", m.version("pythonfmu"))'

variants=("gs-bridge-first:--method gauss_seidel --order bridge-first")
if [ "${COFMUPY_VARIANTS:-all}" = all ]; then
    variants+=("gs-vehicles-first:--method gauss_seidel --order vehicles-first"
               "jacobi:--method jacobi --order bridge-first"
               "single-pass:--method gauss_seidel --order bridge-first --single-pass")
fi

for scen in "${scenarios[@]}"; do
    name=$(basename "$scen" .toml)
    case_dir="$work/$name"
    echo
    echo "== $name ($scen)"
    rm -rf "$case_dir" && mkdir -p "$case_dir"
    "$trainbridge" fmus build "$scen" --out "$case_dir/fmus"
    "$trainbridge" run "$scen" --method coupled --out "$case_dir/coupled"
    for v in "${variants[@]}"; do
        label=${v%%:*}
        # shellcheck disable=SC2086  # the options are words
        "$venv/bin/python" "$here/benchmarks/cofmupy_run.py" "$case_dir/fmus/system.ssp" \
            --reference "$case_dir/coupled/history.csv" --out "$case_dir/cofmupy-$label" ${v#*:} \
            > "$case_dir/cofmupy-$label.log" 2>&1 || { cat "$case_dir/cofmupy-$label.log"; exit 1; }
        echo "-- $label"
        grep '^  ' "$case_dir/cofmupy-$label.log"
    done
done

echo
"$venv/bin/python" - "$work" <<'EOF'
import json, sys
from pathlib import Path
print("| case | CoFmuPy run | peak deflection error | max contact-force error / range "
      "| iterations mean (min-max) | steps stopped by the cap |")
print("|---|---|---|---|---|---|")
for f in sorted(Path(sys.argv[1]).glob("*/cofmupy-*/summary.json")):
    s = json.loads(f.read_text())
    it = s["iterations"]
    print(f"| {f.parent.parent.name} | {f.parent.name[len('cofmupy-'):]} | {s['peak_deflection_error']:+.2e} | "
          f"{s['contact_force_error']:.2e} (after step 1: {s['contact_force_error_after_first_step']:.2e}) | "
          f"{it['mean']:.2f} ({it['min']}-{it['max']}) | {it['steps_stopped_by_cap']} |")
EOF
echo "results in $work"
