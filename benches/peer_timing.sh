#!/usr/bin/env bash
# Timed settle benchmark: jamdem against LIGGGHTS and YADE on the settled 8,000-sphere bed.
#
# LIGGGHTS:  10,000 steps of shared/peers/data/settled_8000.data with in.settle, skin 0.15 mm,
#            OMP_NUM_THREADS=1 ("Loop time of X on 1 procs for 10000 steps with 8000 atoms",
#            second run block; particle-steps/s = 8000 * 10000 / X). With mpirun and two or
#            more cores, also on two MPI ranks (LG2=0 leaves it out): a copy of the deck
#            with "processors 2 1 1" (the default 1 1 2 cuts the 115 mm box at half its
#            height, above the settled bed, and leaves one rank without particles).
# YADE:      shared/peers/yade/settle.py from settled_8000.txt (mode=full, nsettle=1,
#            nmeas=10000, verletDist -0.05: the tuned figure of shared/peers/README.md),
#            its RESULT line's pts_per_s. Skipped with YADE=0 (it takes ~1 minute a run).
# jamdem:    scenes/bench_settle8k.toml from scenes/data/settled_8000.txt, the `timed` stage
#            (10,000 steps) of summary.json, with --threads 1 and --threads 2.
# Side by side: two one-thread jamdem runs at once, pinned with taskset to CPU 0 and CPU 1
#            (with two or more cores; off with PAIR=0). Their sum is what the two CPUs give
#            to two independent jobs in that round, so "two threads / sum" is the team's
#            own parallel efficiency, apart from how fast the host lets the CPUs run.
# Each case runs RUNS times (default 3); the runs are interleaved round by round
# (LIGGGHTS, LIGGGHTS on 2 ranks, jamdem t1, jamdem t2, side by side, LIGGGHTS, ...) so
# that background load hits all alike.
# Prints a markdown table (median, min–max, ratio to LIGGGHTS) with the machine and date.
#
# Usage: benches/peer_timing.sh [--out FILE]        (FILE also gets the table)
# Env:   RUNS=3  THREADS="1 2"  YADE=1  PAIR=1  LG2=1  CARGO_TARGET_DIR=/tmp/target-bench
#        PEERS=<dir with liggghts/, data/>  SKIP_BUILD=1 (use the existing release binary)
set -euo pipefail

OUT_FILE=""
while [ $# -gt 0 ]; do
    case "$1" in
        --out) OUT_FILE="$2"; shift 2 ;;
        -h|--help) sed -n '2,28p' "$0"; exit 0 ;;
        *) echo "unknown argument: $1" >&2; exit 2 ;;
    esac
done

RUNS="${RUNS:-3}"
YADE="${YADE:-1}"
PAIR="${PAIR:-1}"
[ "$(nproc)" -ge 2 ] && command -v taskset >/dev/null 2>&1 || PAIR=0
LG2="${LG2:-1}"
[ "$(nproc)" -ge 2 ] || LG2=0
THREADS="${THREADS:-1 2}"
ROOT="$(git -C "$(dirname "$0")" rev-parse --show-toplevel)"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/tmp/target-bench}"
N=8000
STEPS=10000

# --- locate the peer inputs -------------------------------------------------------------
if [ -z "${PEERS:-}" ]; then
    for d in "$ROOT/../shared/peers" /work/shared/peers; do
        if [ -f "$d/liggghts/in.settle" ] && [ -f "$d/data/settled_8000.data" ]; then PEERS="$d"; break; fi
    done
fi
if [ -z "${PEERS:-}" ] || [ ! -f "$PEERS/liggghts/in.settle" ]; then
    echo "error: cannot find shared/peers (looked in $ROOT/../shared/peers and /work/shared/peers); set PEERS=" >&2
    exit 1
fi
PEERS="$(cd "$PEERS" && pwd)"

# --- (a) LIGGGHTS -----------------------------------------------------------------------
if ! command -v liggghts >/dev/null 2>&1; then
    echo "liggghts not found: installing the Debian package" >&2
    SUDO=""
    [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    $SUDO apt-get update
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y liggghts
fi

# --- (b) YADE ---------------------------------------------------------------------------
if [ "$YADE" = 1 ] && ! command -v yade >/dev/null 2>&1; then
    echo "yade not found: installing the Debian package" >&2
    SUDO=""
    [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    $SUDO apt-get update
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y yade
fi

# --- (c) build jamdem ---------------------------------------------------------------------
JAMDEM="$CARGO_TARGET_DIR/release/jamdem"
if [ -z "${SKIP_BUILD:-}" ]; then
    echo "building jamdem (release, CARGO_TARGET_DIR=$CARGO_TARGET_DIR)" >&2
    (cd "$ROOT" && cargo build --release --bin jamdem >&2)
fi
[ -x "$JAMDEM" ] || { echo "error: $JAMDEM missing" >&2; exit 1; }

WORK="$(mktemp -d /tmp/peer_timing.XXXXXX)"
trap 'rm -rf "$WORK"' EXIT
cp "$PEERS/liggghts/in.settle" "$PEERS/data/settled_8000.data" "$WORK/"
cp "$PEERS/yade/settle.py" "$PEERS/data/settled_8000.txt" "$WORK/"
if [ "$LG2" = 1 ] && ! command -v mpirun >/dev/null 2>&1; then
    echo "mpirun not found (Debian's liggghts brings openmpi-bin): LIGGGHTS on two ranks left out" >&2
    LG2=0
fi
if [ "$LG2" = 1 ]; then
    # The two-rank deck: cut the box along x, so each rank holds half the bed.
    sed 's/^read_data /processors      2 1 1\nread_data /' "$WORK/in.settle" >"$WORK/in.settle.np2"
    grep -q '^processors      2 1 1$' "$WORK/in.settle.np2" \
        || { echo "error: no read_data line in $PEERS/liggghts/in.settle" >&2; exit 1; }
fi

# One YADE run; prints particle-steps/s (its own RESULT line).
run_yade() {
    local k="$1" dir="$WORK/y$1"
    mkdir -p "$dir"
    cp "$WORK/settle.py" "$WORK/settled_8000.txt" "$dir/"
    if ! (cd "$dir" && OMP_NUM_THREADS=1 yade -j1 -n -x settle.py mode=full init=settled_8000.txt \
            nsettle=1 nmeas="$STEPS" verlet=-0.05 tag=bench >out.txt 2>&1); then
        echo "error: YADE run $k failed; last lines:" >&2
        tail -20 "$dir/out.txt" >&2
        exit 1
    fi
    local v
    v="$(grep '^RESULT' "$dir/out.txt" | tail -1 | sed -n 's/.*pts_per_s=\([^ ]*\).*/\1/p')"
    [ -n "$v" ] || { echo "error: no RESULT line from YADE" >&2; tail -20 "$dir/out.txt" >&2; exit 1; }
    awk -v x="$v" 'BEGIN { printf "%.6e\n", x }'
}

# One LIGGGHTS run (round, MPI ranks: 1 runs it directly); prints particle-steps/s.
run_liggghts() {
    local k="$1" np="${2:-1}" dir="$WORK/lg$1_np${2:-1}"
    mkdir -p "$dir"
    cp "$WORK/settled_8000.data" "$dir/"
    local launch=()
    if [ "$np" = 1 ]; then
        cp "$WORK/in.settle" "$dir/in.settle"
    else
        cp "$WORK/in.settle.np2" "$dir/in.settle"
        launch=(mpirun -np "$np")
        [ "$(id -u)" -eq 0 ] && launch+=(--allow-run-as-root)
    fi
    if ! (cd "$dir" && OMP_NUM_THREADS=1 "${launch[@]}" liggghts -in in.settle -var THERMO "$STEPS" -var SKIN 0.00015 \
            -var NSETTLE 0 -var NMEAS "$STEPS" -var DATA settled_8000.data -var TAG dense >out.txt 2>&1); then
        echo "error: LIGGGHTS run $k failed; last lines:" >&2
        tail -20 "$dir/out.txt" >&2
        exit 1
    fi
    # Second "Loop time" line = the NMEAS block (the first is the 0-step NSETTLE block).
    local line
    line="$(grep '^Loop time of' "$dir/out.txt" | sed -n 2p)"
    if ! echo "$line" | grep -q "on $np procs for $STEPS steps with $N atoms"; then
        echo "error: unexpected LIGGGHTS loop line: '$line'" >&2
        exit 1
    fi
    echo "$line" | awk -v n="$N" -v s="$STEPS" '{ printf "%.6e\n", n * s / $4 }'
}

# One jamdem run (threads, round, optional tag and CPU to pin to); prints the timed
# stage's particle-steps/s.
run_jamdem() {
    local t="$1" k="$2${3:-}" dir="$WORK/jd_t$1_$2${3:-}"
    local pin=()
    [ -n "${4:-}" ] && pin=(taskset -c "$4")
    if ! (cd "$ROOT" && "${pin[@]}" "$JAMDEM" run scenes/bench_settle8k.toml --out "$dir" --threads "$t" --quiet \
            --set particles.0.path=data/settled_8000.txt --set stages.0.until.max_duration=1e-5 \
            >"$dir.log" 2>&1); then
        echo "error: jamdem run (threads $t, round $k) failed:" >&2
        tail -20 "$dir.log" >&2
        exit 1
    fi
    python3 - "$dir/summary.json" <<'EOF'
import json, sys
s = json.load(open(sys.argv[1]))
st = [x for x in s["stages"] if x["name"] == "timed"][0]
assert st["steps"] == 10000, st
print("%.6e" % st["particle_steps_per_second"])
EOF
}

# "median min max" of the numbers on stdin.
stats() {
    sort -g | awk '{ v[NR] = $1 } END {
        m = (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2
        printf "%.6e %.6e %.6e\n", m, v[1], v[NR] }'
}

# "median min max" of the round-by-round ratios of two result lists (one value a line).
ratio_stats() {
    paste <(printf '%s' "$1") <(printf '%s' "$2") | awk '{ printf "%.6e\n", $1 / $2 }' | stats
}

# CPU used by other processes in the 2 s before the first round, in % of all CPUs (the
# load average lags by a minute, so it still counts a job that has just ended).
cpu_jiffies() { awk '/^cpu / { print $2 + $3 + $4 + $7 + $8, $5 + $6 }' /proc/stat; }
read -r B0 I0 <<<"$(cpu_jiffies)"
sleep 2
read -r B1 I1 <<<"$(cpu_jiffies)"
BUSY_START="$(awk -v b=$((B1 - B0)) -v i=$((I1 - I0)) 'BEGIN { printf "%.0f", 100 * b / (b + i + (b + i == 0)) }')"
LOAD_START="$(cut -d' ' -f1-3 /proc/loadavg)"
declare -A RES
RES[lg]=""
RES[lg2]=""
RES[y]=""
RES[pair]=""
for t in $THREADS; do RES[t$t]=""; done
for k in $(seq 1 "$RUNS"); do
    v="$(run_liggghts "$k")"; RES[lg]+="$v"$'\n'
    echo "round $k: LIGGGHTS        $v particle-steps/s" >&2
    if [ "$LG2" = 1 ]; then
        v="$(run_liggghts "$k" 2)"; RES[lg2]+="$v"$'\n'
        echo "round $k: LIGGGHTS 2 ranks $v particle-steps/s" >&2
    fi
    if [ "$YADE" = 1 ]; then
        v="$(run_yade "$k")"; RES[y]+="$v"$'\n'
        echo "round $k: YADE            $v particle-steps/s" >&2
    fi
    for t in $THREADS; do
        v="$(run_jamdem "$t" "$k")"; RES[t$t]+="$v"$'\n'
        echo "round $k: jamdem threads $t $v particle-steps/s" >&2
    done
    if [ "$PAIR" = 1 ]; then
        run_jamdem 1 "$k" a 0 >"$WORK/pair_a" &
        pa=$!
        run_jamdem 1 "$k" b 1 >"$WORK/pair_b"
        wait "$pa" || exit 1
        v="$(awk '{ s += $1 } END { printf "%.6e\n", s }' "$WORK/pair_a" "$WORK/pair_b")"
        RES[pair]+="$v"$'\n'
        echo "round $k: side by side    $(cat "$WORK/pair_a") + $(cat "$WORK/pair_b") = $v particle-steps/s" >&2
    fi
done
LOAD_END="$(cut -d' ' -f1-3 /proc/loadavg)"

# --- (d) table --------------------------------------------------------------------------
fmt() { awk -v x="$1" 'BEGIN { printf "%.3e", x }'; }
ratio() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.2f", a / b }'; }
fmt_range() { awk -v a="$1" -v b="$2" 'BEGIN { e = int(log(b) / log(10)); printf "%.2f–%.2fe%d", a / 10^e, b / 10^e, e }'; }
read -r LG_MED LG_MIN LG_MAX <<<"$(printf '%s' "${RES[lg]}" | stats)"

MODEL="$(lscpu | sed -n 's/^Model name:[[:space:]]*//p' | head -1)"
CORES="$(nproc)"
COMMIT="$(git -C "$ROOT" rev-parse --short HEAD)$(git -C "$ROOT" diff --quiet HEAD -- src Cargo.toml || echo '+dirty src')"
LGVER="$(dpkg-query -W -f='${Version}' liggghts 2>/dev/null || echo '?')"
{
    echo "Settled 8k bed, $STEPS steps, particle-steps/s, median of $RUNS (min–max)"
    echo
    echo "| code | threads | median | min–max | ratio to LIGGGHTS (median) |"
    echo "|---|---|---|---|---|"
    echo "| LIGGGHTS $LGVER | 1 | $(fmt "$LG_MED") | $(fmt_range "$LG_MIN" "$LG_MAX") | 1 |"
    if [ "$LG2" = 1 ]; then
        read -r MED MIN MAX <<<"$(printf '%s' "${RES[lg2]}" | stats)"
        RATIO="$(ratio "$MED" "$LG_MED")"
        echo "| LIGGGHTS $LGVER, 2 MPI ranks (2 × 1 × 1) | 2 | $(fmt "$MED") | $(fmt_range "$MIN" "$MAX") | $RATIO |"
    fi
    if [ "$YADE" = 1 ]; then
        read -r MED MIN MAX <<<"$(printf '%s' "${RES[y]}" | stats)"
        RATIO="$(ratio "$MED" "$LG_MED")"
        echo "| YADE $(dpkg-query -W -f='${Version}' yade 2>/dev/null || echo '?') | 1 | $(fmt "$MED") | $(fmt_range "$MIN" "$MAX") | $RATIO |"
    fi
    for t in $THREADS; do
        read -r MED MIN MAX <<<"$(printf '%s' "${RES[t$t]}" | stats)"
        RATIO="$(ratio "$MED" "$LG_MED")"
        echo "| jamdem $COMMIT | $t | $(fmt "$MED") | $(fmt_range "$MIN" "$MAX") | $RATIO |"
    done
    echo
    # Each round runs the codes back to back, so a round's ratio sees one load: the
    # median of the rounds' ratios moves less with the machine than the ratio of medians.
    FIRST_T="${THREADS%% *}"
    echo "Ratios within a round, median (min–max) over the $RUNS rounds:"
    if [ "$LG2" = 1 ]; then
        read -r MED MIN MAX <<<"$(ratio_stats "${RES[lg2]}" "${RES[lg]}")"
        printf -- '- LIGGGHTS 2 ranks / LIGGGHTS 1 rank: %.2f (%.2f–%.2f)\n' "$MED" "$MIN" "$MAX"
    fi
    for t in $THREADS; do
        read -r MED MIN MAX <<<"$(ratio_stats "${RES[t$t]}" "${RES[lg]}")"
        printf -- '- jamdem %s thread(s) / LIGGGHTS: %.2f (%.2f–%.2f)\n' "$t" "$MED" "$MIN" "$MAX"
        if [ "$t" != "$FIRST_T" ]; then
            read -r MED MIN MAX <<<"$(ratio_stats "${RES[t$t]}" "${RES[t$FIRST_T]}")"
            printf -- '- jamdem %s threads / jamdem %s thread: %.2f (%.2f–%.2f)\n' "$t" "$FIRST_T" "$MED" "$MIN" "$MAX"
        fi
    done
    if [ "$PAIR" = 1 ]; then
        read -r MED MIN MAX <<<"$(printf '%s' "${RES[pair]}" | stats)"
        printf -- '- side by side (two one-thread runs at once, one on each CPU), sum: %s (%s)\n' "$(fmt "$MED")" "$(fmt_range "$MIN" "$MAX")"
        read -r MED MIN MAX <<<"$(ratio_stats "${RES[pair]}" "${RES[t$FIRST_T]}")"
        printf -- '- side by side sum / jamdem %s thread (what the host gives two jobs): %.2f (%.2f–%.2f)\n' "$FIRST_T" "$MED" "$MIN" "$MAX"
        if [ -n "${RES[t2]+set}" ]; then
            read -r MED MIN MAX <<<"$(ratio_stats "${RES[t2]}" "${RES[pair]}")"
            printf -- '- jamdem 2 threads / side by side sum (the team'"'"'s own efficiency): %.2f (%.2f–%.2f)\n' "$MED" "$MIN" "$MAX"
        fi
    fi
    echo
    if [ "$BUSY_START" -gt 10 ]; then
        echo "Warning: other processes used $BUSY_START % of the CPUs just before the first round; the figures are noisy."
        echo
    fi
    echo "Machine: $MODEL, $CORES cores; $(date -u '+%Y-%m-%d %H:%M UTC'); other processes' CPU use just before the first round $BUSY_START %; load average at start $LOAD_START, at end $LOAD_END."
} | tee ${OUT_FILE:+"$OUT_FILE"}
