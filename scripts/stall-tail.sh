#!/usr/bin/env bash
# A latency report on a host that stalls: while `supervisor latency` runs
# the stack in real time, its plant and sensor are frozen (SIGSTOP) 40
# times for 20-60 ms each, as a hypervisor stalls a VM, and the report's
# tail lines are printed: past 10 ms the histograms' log buckets give
# p99.9 and p99.99 as figures below the max.
# Usage: scripts/stall-tail.sh (build with `cargo build --release --workspace` first).
set -euo pipefail
bin=$(dirname "$0")/../target/release/supervisor
[ -x "$bin" ] || { echo "build first: cargo build --release --workspace" >&2; exit 2; }
name=stall-$$
out=$(mktemp)
trap 'rm -f "$out"' EXIT
"$bin" latency --duration 10 --name "$name" >"$out" 2>&1 &
run=$!
sleep 1.5
for _ in $(seq 40); do
  pids=$(pgrep -f -- "-proc .*--name $name " | head -2 || true)
  [ -n "$pids" ] && kill -STOP $pids 2>/dev/null || true
  sleep "0.0$((RANDOM % 5 + 2))"
  [ -n "$pids" ] && kill -CONT $pids 2>/dev/null || true
  sleep 0.2
done
wait "$run"
grep -E "loop / hop|loops.plant.wakeup|loops.sensor.wakeup|hops.plant_to_sensor|hops.sensor_to_actuator" "$out"
