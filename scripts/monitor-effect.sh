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

summary() { python3 "$(dirname "$0")/latency-summary.py" "$1"; }

for r in $(seq "$rounds"); do
  for mode in alone monitored; do
    name="monfx-$mode-$$"
    if [ "$mode" = monitored ]; then churn "$name" & fi
    "$bin" latency --name "$name" --duration "$secs" --json-out "$out/$mode$r.json" >/dev/null
    wait
    echo "round $r $mode: $(summary "$out/$mode$r.json")"
  done
done
