#!/usr/bin/env bash
# Measures what serving a stack over Zenoh costs, on loopback:
#  1. a real-time suspension run with `--zenoh-listen`: the bridge's CPU
#     time (/proc/PID/stat, all its threads) for 5 s with no client, then
#     for SECONDS with two remote monitors (`monitor --connect --json`);
#     each monitor's sample rate and the added latency, p50, p99 and max:
#     the supervisor's publication stamp to the monitor's receipt
#     (`delay_us`) and the bridge's send stamp to it (`bridge_delay_us`);
#  2. the stack's own loops, as scripts/monitor-effect.sh measures them:
#     `supervisor latency` ROUNDS times alone and ROUNDS times with a
#     bridge and two remote monitors attached, each run's misses and
#     wake-up and sensor→controller p99.
# Usage: scripts/zenoh-cost.sh [SECONDS] [ROUNDS]   (default 10 and 2;
# SUPERVISOR=path picks the binary)
set -euo pipefail
secs=${1:-10}
rounds=${2:-2}
bin=${SUPERVISOR:-$(dirname "$0")/../target/release/supervisor}
out=$(mktemp -d)
name=zcost-$$
trap 'rm -rf "$out"; "$bin" ctl --name "$name" stop >/dev/null 2>&1 || true; kill $(jobs -p) 2>/dev/null || true' EXIT

free_port() {
  python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}

cpu_s() { # $1: pid; utime + stime, s
  python3 - "$1" <<'PY'
import os, sys
f = open(f"/proc/{sys.argv[1]}/stat").read().rsplit(")", 1)[1].split()
print((int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK"))
PY
}

# 1. Cost, rate and added latency.
ep="tcp/127.0.0.1:$(free_port)"
"$bin" run --name "$name" --duration $((secs + 20)) --zenoh-listen "$ep" 2>"$out/run.log" >/dev/null &
for _ in $(seq 300); do
  grep -q 'Zenoh on' "$out/run.log" && break
  sleep 0.1
done
pid=$(pgrep -f "supervisor bridge --name $name " | head -1)
echo "bridge pid $pid on $ep"
c0=$(cpu_s "$pid"); sleep 5; c1=$(cpu_s "$pid")
mons=()
for m in 1 2; do
  "$bin" monitor --connect "$ep" --name "$name" --json --duration "$secs" >"$out/m$m.jsonl" 2>/dev/null &
  mons+=($!)
done
t0=$(date +%s.%N); c2=$(cpu_s "$pid")
wait "${mons[@]}"
c3=$(cpu_s "$pid"); t1=$(date +%s.%N)
python3 - "$out" "$secs" "$c0" "$c1" "$c2" "$c3" "$t0" "$t1" <<'PY'
import json, sys
out, secs = sys.argv[1], float(sys.argv[2])
c0, c1, c2, c3, t0, t1 = map(float, sys.argv[3:9])
print(f"bridge CPU: {100 * (c1 - c0) / 5:.1f} % of a core without a client, "
      f"{100 * (c3 - c2) / (t1 - t0):.1f} % with two remote monitors")
for m in (1, 2):
    rows = [json.loads(l) for l in open(f"{out}/m{m}.jsonl")]
    line = f"monitor {m}: {len(rows) / secs:.1f} samples/s"
    for key in ("delay_us", "bridge_delay_us"):
        d = sorted(r[key] for r in rows if r.get(key) is not None)
        q = lambda p: d[min(len(d) - 1, int(p * len(d)))]
        line += f", {key} p50 {q(0.5):.0f} p99 {q(0.99):.0f} max {d[-1]:.0f} ({len(d)})"
    print(line)
PY
"$bin" ctl --name "$name" stop >/dev/null 2>&1 || true
wait 2>/dev/null || true

# 2. The loops with and without a bridge and two remote monitors.
summary() { python3 "$(dirname "$0")/latency-summary.py" "$1"; }

served() { # $1: stack name, $2: endpoint
  "$bin" bridge --name "$1" --zenoh-listen "$2" >/dev/null 2>&1 &
  sleep 2
  for m in 1 2; do
    "$bin" monitor --connect "$2" --name "$1" --json >/dev/null 2>&1 &
  done
  wait
}

for r in $(seq "$rounds"); do
  for mode in alone bridged; do
    stack="zfx-$mode-$$"
    if [ "$mode" = bridged ]; then served "$stack" "tcp/127.0.0.1:$(free_port)" & fi
    "$bin" latency --name "$stack" --duration "$secs" --json-out "$out/$mode$r.json" >/dev/null
    wait
    echo "round $r $mode: $(summary "$out/$mode$r.json")"
  done
done
