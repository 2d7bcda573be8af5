#!/usr/bin/env bash
# How much faster than real time the lock-step and sim clocks run: each rig
# ROUNDS times per clock, wall time of the whole `supervisor run` (start-up
# included), as median (min-max), the real-time factor, and lock-step's
# ratio to sim measured in the same run. No recording is written.
# Usage: scripts/clock-speed.sh [ROUNDS] (build with `cargo build --release
# --workspace` first).
set -euo pipefail
rounds=${1:-7}
bin=$(dirname "$0")/../target/release/supervisor
[ -x "$bin" ] || { echo "build first: cargo build --release --workspace" >&2; exit 2; }
out=$(mktemp)
trap 'rm -f "$out"' EXIT
for spec in suspension:10 bearing:2 pushpull:2; do
  rig=${spec%:*}; secs=${spec#*:}
  for r in $(seq "$rounds"); do
    for clock in lockstep sim; do
      t0=$(date +%s.%N)
      "$bin" run --rig "$rig" --clock "$clock" --duration "$secs" --name "speed-$$" >/dev/null 2>&1
      t1=$(date +%s.%N)
      echo "$rig $secs $clock $t0 $t1" >>"$out"
    done
  done
done
python3 - "$out" <<'PY'
import sys, statistics as st
runs = {}
for line in open(sys.argv[1]):
    rig, secs, clock, t0, t1 = line.split()
    runs.setdefault((rig, float(secs)), {}).setdefault(clock, []).append(float(t1) - float(t0))
print("| rig | simulated | clock | wall median (min-max) | x real time | lockstep / sim |")
print("| --- | --- | --- | --- | --- | --- |")
for (rig, secs), by in runs.items():
    ratio = st.median(by["lockstep"]) / st.median(by["sim"])
    for clock in ("lockstep", "sim"):
        w = by[clock]
        m = st.median(w)
        print(f"| {rig} | {secs:g} s | {clock} | {m:.3f} s ({min(w):.3f}-{max(w):.3f}) | {secs / m:.0f}x | {ratio:.1f} |" if clock == "lockstep"
              else f"| {rig} | {secs:g} s | {clock} | {m:.3f} s ({min(w):.3f}-{max(w):.3f}) | {secs / m:.0f}x | |")
PY
