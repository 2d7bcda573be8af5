#!/usr/bin/env bash
# Measures whether monitors change the loops' timing in real time: runs
# `supervisor latency` twice per round, once alone and once while monitors
# attach and detach 50 times and one is held stopped (SIGSTOP) for 5 s,
# and prints each run's miss counts and the wake-up and sensor→controller
# p99. Usage: scripts/monitor-effect.sh [ROUNDS] [SECONDS]
set -euo pipefail
rounds=${1:-2}
secs=${2:-12}
bin=$(dirname "$0")/../target/release/supervisor
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT

churn() { # $1: stack name
  sleep 2
  for _ in $(seq 50); do
    timeout 0.1 "$bin" monitor --name "$1" --json >/dev/null 2>&1 || true
  done
  "$bin" monitor --name "$1" --json >/dev/null 2>&1 &
  local m=$!
  sleep 0.5
  kill -STOP "$m"; sleep 5; kill -CONT "$m"; kill "$m" 2>/dev/null || true
  wait "$m" 2>/dev/null || true
}

summary() { # $1: json
  python3 - "$1" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
loops = {f"{l}.{k}": v for l, d in r["loops"].items() for k, v in d.items()}
stats = {**loops, **r["hops"]}
miss = sum(v.get("misses", 0) for v in stats.values())
w, s = loops["control.wakeup"], r["hops"]["sensor_to_controller"]
print(f"misses={miss} control.wakeup p99={w['p99_us']:.0f}us max={w['max_us']:.0f}us "
      f"sensor_to_controller p99={s['p99_us']:.0f}us max={s['max_us']:.0f}us")
PY
}

for r in $(seq "$rounds"); do
  for mode in alone monitored; do
    name="monfx-$mode-$$"
    if [ "$mode" = monitored ]; then churn "$name" & fi
    "$bin" latency --name "$name" --duration "$secs" --json-out "$out/$mode$r.json" >/dev/null
    wait
    echo "round $r $mode: $(summary "$out/$mode$r.json")"
  done
done
