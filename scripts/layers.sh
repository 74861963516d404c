#!/usr/bin/env bash
# Layer check: reads every `crate::…` path in src/**/*.rs and fails (exit 1, one line per
# break: file:line, the rule, the path) when a file uses a layer it may not.
#
# The rules (ARCHITECTURE.md, "Layer rules"):
#   (a) src/engine/       uses crate::engine and crate::Vec3 only.
#   (b) src/output/       uses crate::engine, crate::output (and crate::Vec3) only;
#       src/experiments/  uses crate::engine, crate::output, crate::experiments (and
#                         crate::Vec3) only. An experiment is an Output (it writes rows),
#                         so experiments may use output; output never uses experiments.
#   (c) src/scene/        uses crate::engine, crate::output::probes, crate::scene (and
#                         crate::Vec3) only.
#   (d) src/calibration/  uses crate::output::table (or its re-export crate::output::Table),
#                         crate::output::plot and crate::calibration only; src/calibration/sweep.rs may also
#                         use crate::run and crate::scene.
#   (e) no .rs file under src/engine, src/output, src/experiments, src/scene tests a name
#       against a literal starting with "load" (starts_with("load…"), == "load…",
#       != "load…", or a match arm "load…" =>), except src/scene/stages.rs, where the declared stage role
#       defaults from that prefix for old scenes. Such literals in src/run/ and
#       startswith("load") in the Python files of those trees are reported as warnings
#       (LAYERS_STRICT=1 makes them failures too).
#   (f) no import circle among the top modules engine, scene, run, output, experiments,
#       peers, calibration, check (edges from the crate:: paths).
#
# What is read: lines that are not comments (a line starting with `//` is skipped, and a
# trailing ` // …` is cut), outside `#[cfg(test)]` modules (from `#[cfg(test)]` + `mod … {`
# at column 0 to the next `}` at column 0, rustfmt's layout). `super::` paths are not
# followed (they stay inside a module tree unless they climb out with `super::super`). A
# grouped `use crate::{…}` cannot be read per layer and is itself reported.
# Run from anywhere: `bash scripts/layers.sh`.
set -euo pipefail
cd "$(dirname "$0")/.."

files=$(find src -name '*.rs' | sort)
# One record per crate:: path: file<TAB>line<TAB>path.
# shellcheck disable=SC2086
# The awk rules both scans start with: skip `#[cfg(test)]` modules and `//` comment lines.
SKIP_TESTS_AND_COMMENTS='
  FNR == 1 { skip = 0; pending = 0 }
  /^#\[cfg\(test\)\]/ { pending = 1; next }
  pending && /^(pub )?mod [A-Za-z_0-9]+ *\{/ { skip = 1; pending = 0; next }
  { pending = 0 }
  skip { if ($0 ~ /^}/) skip = 0; next }
  /^[ \t]*\/\// { next }
'
paths=$(awk "$SKIP_TESTS_AND_COMMENTS"'
  {
    line = $0
    sub(/[ \t]\/\/.*$/, "", line)
    while (match(line, /crate::(\{|[A-Za-z_][A-Za-z0-9_]*(::[A-Za-z_][A-Za-z0-9_]*)*)/)) {
      printf "%s\t%d\t%s\n", FILENAME, FNR, substr(line, RSTART, RLENGTH)
      line = substr(line, RSTART + RLENGTH)
    }
  }' $files)

fail=0
report() { echo "$1"; fail=1; }

# Rules (a)–(d).
while IFS=$'\t' read -r file line path; do
  [ -n "$file" ] || continue
  rel=${file#src/}
  top=${rel%%/*}
  top=${top%.rs}
  target=${path#crate::}
  target=${target%%::*}
  where="$file:$line"
  if [ "$target" = "{" ]; then
    report "$where: grouped \`use crate::{…}\`: write one use line per top module so the layer check can read it"
    continue
  fi
  case "$top" in
    engine)
      case "$target" in engine | Vec3) ;; *)
        report "$where: rule (a) engine/ uses only crate::engine and crate::Vec3, not $path" ;;
      esac ;;
    output)
      case "$target" in engine | output | Vec3) ;; *)
        report "$where: rule (b) output/ uses only crate::engine and crate::output, not $path" ;;
      esac ;;
    experiments)
      case "$target" in engine | output | experiments | Vec3) ;; *)
        report "$where: rule (b) experiments/ uses only crate::engine, crate::output and crate::experiments, not $path" ;;
      esac ;;
    scene)
      case "$path" in
        crate::engine | crate::engine::* | crate::scene | crate::scene::* | crate::Vec3) ;;
        crate::output::probes | crate::output::probes::*) ;;
        *) report "$where: rule (c) scene/ uses only crate::engine, crate::output::probes and crate::scene, not $path" ;;
      esac ;;
    calibration)
      case "$path" in
        crate::calibration | crate::calibration::*) ;;
        crate::output::table | crate::output::table::* | crate::output::Table) ;;
        crate::output::plot | crate::output::plot::*) ;;
        crate::run | crate::run::* | crate::scene | crate::scene::*)
          [ "$rel" = calibration/sweep.rs ] ||
            report "$where: rule (d) only calibration/sweep.rs may use run/ and scene/, not $rel ($path)" ;;
        *) report "$where: rule (d) calibration/ uses only crate::output::table, crate::output::plot and crate::calibration (sweep.rs also run, scene), not $path" ;;
      esac ;;
  esac
done <<< "$paths"

# Rule (e): stage names below run/.
strict=${LAYERS_STRICT:-0}
load_literals() { # files…: file:line:text of "load… literals outside comments and test modules
  awk "$SKIP_TESTS_AND_COMMENTS"'
    /(starts_with|strip_prefix|contains)\([ \t]*"load|[=!]= *"load|"load[^"]*" *=>/ { t = $0; sub(/^[ \t]+/, "", t); printf "%s:%d: %s\n", FILENAME, FNR, t }' "$@"
}
for tree in engine output experiments scene; do
  [ -d "src/$tree" ] || continue
  mapfile -t rs < <(find "src/$tree" -name '*.rs' ! -path src/scene/stages.rs | sort)
  [ ${#rs[@]} -gt 0 ] || continue
  while IFS= read -r hit; do
    [ -n "$hit" ] && report "${hit%%: *}: rule (e) a stage-name literal \"load…\" below run/: ${hit#*: }"
  done < <(load_literals "${rs[@]}")
done
warn() {
  if [ "$strict" = 1 ]; then report "$1"; else echo "warning: $1"; fi
}
if [ -d src/run ]; then
  mapfile -t rs < <(find src/run -name '*.rs' | sort)
  while IFS= read -r hit; do
    [ -n "$hit" ] && warn "${hit%%: *}: rule (e) run/ tests a stage name where a stage role would do: ${hit#*: }"
  done < <(load_literals "${rs[@]}")
fi
for tree in engine output experiments scene; do
  [ -d "src/$tree" ] || continue
  while IFS= read -r hit; do
    [ -n "$hit" ] && warn "${hit%%:*}:$(cut -d: -f2 <<< "$hit"): rule (e) a Python helper tests a stage name: $(cut -d: -f3- <<< "$hit" | sed 's/^ *//')"
  done < <(grep -rn --include='*.py' 'startswith("load' "src/$tree" || true)
done

# Rule (f): no circle among the top modules.
if ! python3 - "$paths" <<'PY'
import sys
tops = ["engine", "scene", "run", "output", "experiments", "peers", "calibration", "check"]
edges = {}
for rec in sys.argv[1].splitlines():
    if not rec.strip():
        continue
    file, line, path = rec.split("\t")
    rel = file[len("src/"):]
    src = rel.split("/")[0].removesuffix(".rs")
    dst = path[len("crate::"):].split("::")[0]
    if src in tops and dst in tops and src != dst:
        edges.setdefault((src, dst), f"{file}:{line}")
graph = {t: sorted(d for (s, d) in edges if s == t) for t in tops}
cycles, state, stack = [], {}, []
def visit(t):
    state[t] = 1
    stack.append(t)
    for d in graph[t]:
        if state.get(d) == 1:
            cycles.append(stack[stack.index(d):] + [d])
        elif d not in state:
            visit(d)
    stack.pop()
    state[t] = 2
for t in tops:
    if t not in state:
        visit(t)
for c in cycles:
    arrows = ", ".join(f"{a} → {b} ({edges[(a, b)]})" for a, b in zip(c, c[1:]))
    print(f"rule (f) import circle {' → '.join(c)}: {arrows}")
sys.exit(1 if cycles else 0)
PY
then
  fail=1
fi

if [ "$fail" -ne 0 ]; then
  echo "layers: FAILED (rules at the top of scripts/layers.sh)"
  exit 1
fi
echo "layers: ok"
