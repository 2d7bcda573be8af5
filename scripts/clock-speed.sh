#!/usr/bin/env bash
# How much faster than real time the lock-step and sim clocks run: each rig
# ROUNDS times per clock, wall time of the whole `supervisor run` (start-up
# included), as median (min-max), the real-time factor, and lock-step's
# ratio to sim measured in the same run. With BASELINE=path/to/supervisor
# (another build, say main's, with its children beside it), that binary
# runs alternately with this one and each row gets its median and the
# ratio of this one's to it.
# No recording is written.
# Usage: [BASELINE=BIN] scripts/clock-speed.sh [ROUNDS] (build with
# `cargo build --release --workspace` first).
set -euo pipefail
rounds=${1:-7}
bin=$(dirname "$0")/../target/release/supervisor
[ -x "$bin" ] || { echo "build first: cargo build --release --workspace" >&2; exit 2; }
baseline=${BASELINE:-}
[ -z "$baseline" ] || [ -x "$baseline" ] || { echo "BASELINE=$baseline is not an executable" >&2; exit 2; }
out=$(mktemp)
trap 'rm -f "$out"' EXIT
for spec in suspension:10 bearing:2 pushpull:2; do
  rig=${spec%:*}; secs=${spec#*:}
  for r in $(seq "$rounds"); do
    for clock in lockstep sim; do
      for which in this ${baseline:+baseline}; do
        b=$bin; [ "$which" = this ] || b=$baseline
        t0=$(date +%s.%N)
        "$b" run --rig "$rig" --clock "$clock" --duration "$secs" --name "speed-$$" >/dev/null 2>&1 ||
          { echo "$b run --rig $rig --clock $clock failed" >&2; exit 1; }
        t1=$(date +%s.%N)
        echo "$rig $secs $clock $which $t0 $t1" >>"$out"
      done
    done
  done
done
python3 - "$out" <<'PY'
import sys, statistics as st
runs = {}
for line in open(sys.argv[1]):
    rig, secs, clock, which, t0, t1 = line.split()
    runs.setdefault((rig, float(secs)), {}).setdefault((clock, which), []).append(float(t1) - float(t0))
base = any(w == "baseline" for by in runs.values() for (_, w) in by)
head = "| rig | simulated | clock | wall median (min-max) | x real time | lockstep / sim |"
rule = "| --- | --- | --- | --- | --- | --- |"
if base:
    head += " baseline median | / baseline |"
    rule += " --- | --- |"
print(head)
print(rule)
for (rig, secs), by in runs.items():
    ratio = st.median(by[("lockstep", "this")]) / st.median(by[("sim", "this")])
    for clock in ("lockstep", "sim"):
        w = by[(clock, "this")]
        m = st.median(w)
        row = f"| {rig} | {secs:g} s | {clock} | {m:.3f} s ({min(w):.3f}-{max(w):.3f}) | {secs / m:.0f}x | {f'{ratio:.1f}' if clock == 'lockstep' else ''} |"
        if base:
            b = st.median(by[(clock, "baseline")])
            row += f" {b:.3f} s | {m / b:.2f} |"
        print(row)
PY
