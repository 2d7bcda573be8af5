#!/usr/bin/env bash
# How fast a controller in Python answers in real time, against
# control-proc: ROUNDS alternating 10 s `supervisor latency` reports of the
# suspension, one with the Python port of its law under --controller-cmd
# (examples/python/suspension_law.py), one with control-proc, and the
# median (min-max) of each over the rounds, with the ratio of the medians.
# Usage: scripts/latency-python-controller.sh [ROUNDS] (build with
# `cargo build --release --workspace` first; needs `pip install iceoryx2==0.10.0`).
set -euo pipefail
rounds=${1:-3}
repo=$(cd "$(dirname "$0")/.." && pwd)
bin=$repo/target/release/supervisor
[ -x "$bin" ] || { echo "build first: cargo build --release --workspace" >&2; exit 2; }
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
"$bin" design --rig suspension --out "$dir/k.toml" >/dev/null
for i in $(seq "$rounds"); do
    "$bin" latency --duration 10 --name "latpy$$" --json-out "$dir/python$i.json" \
        --controller-cmd "python3 $repo/examples/python/suspension_law.py $dir/k.toml" >/dev/null 2>&1
    "$bin" latency --duration 10 --name "latrs$$" --json-out "$dir/rust$i.json" >/dev/null 2>&1
done
python3 - "$dir" "$rounds" <<'PY'
import json, statistics, sys
d, n = sys.argv[1], int(sys.argv[2])
rows = [("hops.measurement_to_command", "p50_us"), ("hops.measurement_to_command", "p99_us"),
        ("hops.controller_compute", "p50_us"), ("hops.controller_compute", "p99_us"),
        ("hops.controller_compute", "misses")]
def get(tag, i, hop, q):
    return json.load(open(f"{d}/{tag}{i}.json"))["hops"][hop.split(".")[1]][q]
print(f"{'µs (median (min-max) of ' + str(n) + ' runs)':<44} {'Python':>22} {'control-proc':>22} {'ratio':>6}")
for hop, q in rows:
    cols = []
    for tag in ("python", "rust"):
        v = [get(tag, i, hop, q) for i in range(1, n + 1)]
        cols.append((statistics.median(v), min(v), max(v)))
    ratio = cols[0][0] / cols[1][0] if cols[1][0] else float("inf")
    fmt = lambda c: f"{c[0]:g} ({c[1]:g}-{c[2]:g})"
    print(f"{hop + ' ' + q:<44} {fmt(cols[0]):>22} {fmt(cols[1]):>22} {ratio:>6.2f}")
PY
