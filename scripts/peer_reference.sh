#!/usr/bin/env bash
# Regenerate the reference peer outputs kept in scenes/crosscheck/reference/: runs
# `jamdem crosscheck` on every fast case and keeps, per case and peer, the peer's
# probes.csv and final.csv, the deck it ran, and report.md; VERSIONS.md records the peer
# versions, the date and every command. The tests run the peers live; these files let a
# reader see what the peers gave without installing them.
#   bash scripts/peer_reference.sh
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --bin jamdem
JAMDEM=target/release/jamdem
REF=scenes/crosscheck/reference
WORK="$(mktemp -d /tmp/peer_reference.XXXXXX)"
trap 'rm -rf "$WORK"' EXIT
rm -rf "$REF"
mkdir -p "$REF"
{
  echo "# Reference peer outputs"
  echo
  echo "Written by \`bash scripts/peer_reference.sh\` on $(date -u '+%Y-%m-%d %H:%M UTC'), jamdem $(git rev-parse --short HEAD)."
  echo
  echo "- LIGGGHTS: Debian liggghts $(dpkg-query -W -f='${Version}' liggghts), run as \`OMP_NUM_THREADS=1 liggghts -in in.jamdem\`"
  echo "- YADE: Debian yade $(dpkg-query -W -f='${Version}' yade), run as \`OMP_NUM_THREADS=1 yade -j1 -n -x run.py\`"
  echo
  echo "| case | command |"
  echo "|---|---|"
} > "$REF/VERSIONS.md"
case_run() {
  local name="$1" scene="$2"; shift 2
  local args=("crosscheck" "$scene" "--with" "both" "--out" "$WORK/$name")
  for s in "$@"; do args+=("--set" "$s"); done
  echo "== $name" >&2
  "$JAMDEM" "${args[@]}" >&2
  mkdir -p "$REF/$name"
  cp "$WORK/$name/report.md" "$WORK/$name"/compare_*.png "$REF/$name/"
  for peer in liggghts yade; do
    mkdir -p "$REF/$name/$peer"
    for f in probes.csv final.csv final.dump in.jamdem run.py; do
      [ -f "$WORK/$name/$peer/$f" ] && cp "$WORK/$name/$peer/$f" "$REF/$name/$peer/"
    done
  done
  echo "| $name | \`jamdem ${args[*]/#$WORK\/$name/DIR}\` |" >> "$REF/VERSIONS.md"
}
case_run two_sphere_e1 scenes/crosscheck/two_sphere.toml
case_run two_sphere_e05 scenes/crosscheck/two_sphere.toml materials.0.restitution=0.5
case_run chung_ooi_test1_glass scenes/chung_ooi/test1_glass.toml
case_run chung_ooi_test2_al scenes/chung_ooi/test2_al.toml
case_run chung_ooi_test3_e05 scenes/chung_ooi/test3.toml materials.0.restitution=0.5
case_run oblique_wall_30deg scenes/crosscheck/oblique_wall.toml
echo "wrote $REF" >&2
