#!/usr/bin/env bash
# Mutation testing of the numerical core with mutmut 3, in a throwaway clone.
#
#   benchmarks/mutation.sh                      # every module of models/, one after the other
#   benchmarks/mutation.sh trainbridge.models.integrators trainbridge.models.bridge.elements
#
# The working tree and its installed package are never touched: the script clones the
# committed HEAD into a scratch folder, builds a venv there and runs mutmut on one core.
# mutmut imports the mutated copy from mutants/<package path>, so the clone is laid out as the
# installed package (trainbridge/models, trainbridge/fmus, trainbridge/orchestrator) and the
# package is not pip-installed; [tool.mutmut] in pyproject.toml holds the rest.
# Prints the kill rate per module and lists the survivors.
#
# Environment: MUTATION_WORKDIR (scratch folder, default a new temp dir), PYTHON (default python3),
# MUTATION_CHILDREN (parallel mutants, default 1: the shared machine has two cores),
# MUTATION_TESTS (test files, space-separated, instead of the selection in pyproject.toml: a
# module used by every solver is run against its own tests only, a lower bound of its kill rate
# in a fraction of the time).
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
work=${MUTATION_WORKDIR:-$(mktemp -d -t trainbridge-mutation.XXXXXX)}
python=${PYTHON:-python3}
children=${MUTATION_CHILDREN:-1}
if [ "$#" -gt 0 ]; then
    modules=("$@")
else
    # every module of the numerical core (mutmut skips decorated, i.e. compiled, functions)
    mapfile -t modules < <(cd "$here" && find models -name '*.py' ! -name '__init__.py' | sort |
                           sed -e 's/\.py$//' -e 's#/#.#g' -e 's/^/trainbridge./')
fi

echo "scratch clone: $work/repo"
rm -rf "$work/repo"
git clone -q "$here" "$work/repo"
cd "$work/repo"
mkdir trainbridge
mv models fmus orchestrator trainbridge/
# The clone's [tool.mutmut]: the test selection replaced by MUTATION_TESTS if given, and
# only_mutate narrowed to the modules of this run (generating the mutants of every module of
# models/ takes minutes, of one module seconds).
MUTATION_TESTS="${MUTATION_TESTS:-}" "$python" - "${modules[@]}" <<'PY'
import os
import re
import sys
from pathlib import Path

p = Path("pyproject.toml")
text = p.read_text()
if os.environ["MUTATION_TESTS"]:
    tests = ", ".join(f'"{t}"' for t in os.environ["MUTATION_TESTS"].split())
    text = re.sub(r"pytest_add_cli_args_test_selection = \[[^\]]*\]",
                  f"pytest_add_cli_args_test_selection = [{tests}]", text)
paths = ", ".join(f'"{m.replace(".", "/")}.py"' for m in sys.argv[1:])
text = re.sub(r"only_mutate = \[[^\]]*\]", f"only_mutate = [{paths}]", text)
# the example files that tests read (bridge files, scenarios) beside the mutated copy
if "also_copy" not in text:
    text = text.replace("[tool.mutmut]\n", '[tool.mutmut]\nalso_copy = ["examples/"]\n', 1)
p.write_text(text)
PY

if [ ! -x "$work/venv/bin/python" ]; then
    "$python" -m venv "$work/venv"
    # the runtime dependencies from pyproject.toml, plus the test tools (pytest-xdist for the
    # `-n 0` of [tool.mutmut]'s pytest arguments); not the package itself
    # (one requirement a line: a requirement may carry an environment marker with spaces)
    "$work/venv/bin/python" -c 'import tomllib; print("\n".join(tomllib.load(open("pyproject.toml", "rb"))["project"]["dependencies"]))' > "$work/requirements.txt"
    "$work/venv/bin/pip" install -q -r "$work/requirements.txt" "pytest>=8" "pytest-xdist>=3.5" "hypothesis>=6.100" "mutmut>=3.3,<4"
fi

export PYTHONHASHSEED=0
for mod in "${modules[@]}"; do
    path="$(echo "$mod" | tr . /).py"
    [ -f "$path" ] || { echo "skip $mod: no $path in this commit"; continue; }
    echo "== $mod"
    "$work/venv/bin/mutmut" run --max-children "$children" "$mod.*" > "$work/mutmut-$mod.log" 2>&1 || {
        echo "mutmut failed for $mod, see $work/mutmut-$mod.log"; tail -n 20 "$work/mutmut-$mod.log"; exit 1; }
done

# kill rate per module from mutmut's result files (mutants/<path>.meta)
"$work/venv/bin/python" - "${modules[@]}" <<'EOF'
import json
import sys
from pathlib import Path

from mutmut.stats import status_by_exit_code

rows = []
for mod in sys.argv[1:]:
    meta = Path("mutants") / (mod.replace(".", "/") + ".py.meta")
    if not meta.exists():
        continue
    codes = json.loads(meta.read_text())["exit_code_by_key"]
    status = {k: status_by_exit_code[v] for k, v in codes.items()}
    killed = sum(s in ("killed", "timeout", "caught by type check", "segfault") for s in status.values())
    left = sorted(k for k, s in status.items() if s not in ("killed", "timeout", "caught by type check", "segfault"))
    rows.append((mod, len(status), killed, left, status))
print()
print("| module | mutants | killed | survived | kill rate |")
print("| --- | ---: | ---: | ---: | ---: |")
for mod, n, killed, left, _ in rows:
    print(f"| {mod} | {n} | {killed} | {len(left)} | {100.0 * killed / max(n, 1):.1f} % |")
for mod, _, _, left, status in rows:
    for k in left:
        print(f"  {status[k]}: {k}")
EOF
echo "inspect a survivor: cd $work/repo && $work/venv/bin/mutmut show <name>"
