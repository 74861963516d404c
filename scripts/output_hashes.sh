#!/usr/bin/env bash
# md5 (first 8 hex digits) of the reference outputs that a refactoring must leave bit for
# bit unchanged: the 8k bench's 4,000-step final.csv, and vpp_small's final.csv,
# stress_strain.csv and series.csv (~1 min per thread count on 2 cores).
#   bash scripts/output_hashes.sh                 # two threads
#   THREADS="1 2" bash scripts/output_hashes.sh   # each thread count (they must agree)
#   VPP=0 bash scripts/output_hashes.sh           # the 8k bench only (seconds)
# Uses target/release/jamdem (CARGO_TARGET_DIR if set); build it first.
set -euo pipefail
cd "$(dirname "$0")/.."
J="${CARGO_TARGET_DIR:-target}/release/jamdem"
[ -x "$J" ] || { echo "error: $J missing: cargo build --release --bin jamdem" >&2; exit 1; }
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT
h() { md5sum "$1" | cut -c1-8; }
for t in ${THREADS:-2}; do
    "$J" run scenes/bench_settle8k.toml --out "$OUT/b8k$t" --threads "$t" --quiet \
        --set particles.0.path=data/settled_8000.txt --set stages.0.until.max_duration=1e-5 \
        --set stages.1.steps=4000
    echo "threads $t: bench8k final $(h "$OUT/b8k$t/final.csv")"
    if [ "${VPP:-1}" = 1 ]; then
        "$J" run scenes/vpp_small.toml --out "$OUT/vpp$t" --threads "$t" --quiet 2>/dev/null
        # stress_strain.csv gained columns after its first 35 on 2026-12-17 (the sliding
        # fraction by partner, the grain-scale diagnostics): `first35` hashes the columns
        # the earlier references (34aa97b3) were taken over.
        cut -d, -f1-35 "$OUT/vpp$t/stress_strain.csv" > "$OUT/vpp$t/first35.csv"
        echo "threads $t: vpp_small final $(h "$OUT/vpp$t/final.csv") stress_strain $(h "$OUT/vpp$t/stress_strain.csv") first35 $(h "$OUT/vpp$t/first35.csv") series $(h "$OUT/vpp$t/series.csv")"
    fi
done
