#!/usr/bin/env bash
# What a recording costs the lock-step and sim clocks: 10 s of the
# suspension (its built-in square-wave reference), without a recording and
# with `--record run.csv` and `--record run.mcap`, alternated in each round;
# wall time of the whole `supervisor run`, as median (min-max) over ROUNDS
# and each recording's ratio to the unrecorded run of the same clock (the
# median of each round's ratio), and
# each format's bytes per simulated second. Then lock-step beside
# `stress-ng --cpu 2` against idle (2 s, alternated), when stress-ng is
# installed; its recordings must equal the idle ones byte for byte.
# With BASELINE=path/to/supervisor (another build, its children beside
# it), that binary runs alternately with this one and each row gets its
# median and the ratio of this one's to it.
# Usage: [BASELINE=BIN] scripts/record-speed.sh [ROUNDS] (default 7; build
# with `cargo build --release --workspace` first).
set -euo pipefail
rounds=${1:-7}
bin=$(cd "$(dirname "$0")/.." && pwd)/target/release/supervisor
[ -x "$bin" ] || { echo "build first: cargo build --release --workspace" >&2; exit 2; }
baseline=${BASELINE:-}
[ -z "$baseline" ] || [ -x "$baseline" ] || { echo "BASELINE=$baseline is not an executable" >&2; exit 2; }
dir=$(mktemp -d)
stress=
trap '[ -z "$stress" ] || kill "$stress" 2>/dev/null; rm -rf "$dir"' EXIT
times=$dir/times
secs=10
run() { # clock format seconds tag [binary]
  local a=() b=${5:-$bin} which=this
  [ "$b" = "$bin" ] || which=baseline
  [ "$2" = none ] || a=(--record "$dir/$4.$which.$2")
  local t0 t1
  t0=$(date +%s.%N)
  "$b" run --rig suspension --clock "$1" --duration "$3" --name "recspeed-$$" "${a[@]}" >/dev/null 2>&1 ||
    { echo "$b run --clock $1 --record $2 failed" >&2; exit 1; }
  t1=$(date +%s.%N)
  echo "$1 $2 $4 $which $t0 $t1" >>"$times"
}
for r in $(seq "$rounds"); do
  for clock in lockstep sim; do
    for format in none csv mcap; do
      run "$clock" "$format" "$secs" "$clock"
      [ -z "$baseline" ] || run "$clock" "$format" "$secs" "$clock" "$baseline"
    done
  done
done
for format in csv mcap; do
  mv "$dir/lockstep.this.$format" "$dir/lockstep.$format"
  mv "$dir/sim.this.$format" "$dir/sim.$format"
  cmp -s "$dir/lockstep.$format" "$dir/sim.$format" ||
    { echo "lock-step and sim recorded different $format bytes" >&2; exit 1; }
  echo "$format $(stat -c %s "$dir/lockstep.$format")" >>"$dir/sizes"
done
if command -v stress-ng >/dev/null; then
  for r in 1 2 3; do
    run lockstep csv 2 idle
    [ -z "$baseline" ] || run lockstep csv 2 idle "$baseline"
    stress-ng --cpu 2 --quiet &
    stress=$!
    sleep 1
    run lockstep csv 2 loaded
    [ -z "$baseline" ] || run lockstep csv 2 loaded "$baseline"
    kill "$stress"; wait "$stress" 2>/dev/null || true
    stress=
    cmp -s "$dir/idle.this.csv" "$dir/loaded.this.csv" ||
      { echo "lock-step beside stress-ng recorded other bytes than idle" >&2; exit 1; }
  done
fi
# Real time: the supervisor's overruns with and without an MCAP recording,
# 5 s each, alternated, as the run's summary line counts them.
for r in 1 2 3; do
  for format in none mcap; do
    a=()
    [ "$format" = none ] || a=(--record "$dir/rt.mcap")
    over=$("$bin" run --rig suspension --duration 5 --name "recspeed-$$" "${a[@]}" 2>&1 |
      sed -n 's/.* \([0-9][0-9]*\) supervisor overruns.*/\1/p' | tail -1)
    echo "$format ${over:-?}" >>"$dir/overruns"
  done
done
python3 - "$times" "$dir/sizes" "$secs" "$dir/overruns" <<'PY'
import sys, statistics as st
runs = {}
for line in open(sys.argv[1]):
    clock, fmt, tag, which, t0, t1 = line.split()
    runs.setdefault((tag, which), {}).setdefault(fmt, []).append(float(t1) - float(t0))
secs = float(sys.argv[3])
sizes = dict(l.split() for l in open(sys.argv[2]))
base = any(w == "baseline" for (_, w) in runs)
n = len(runs[("sim", "this")]["none"])
print(f"10 s of the suspension, medians of {n} alternated runs; each ratio is the median of\n"
      "the ratios of the runs of one round\n")
head = "| clock | recording | wall median (min-max) | / unrecorded | bytes per simulated s |"
rule = "| --- | --- | --- | --- | --- |"
if base:
    head += " baseline median | / unrecorded | this / baseline |"
    rule += " --- | --- | --- |"
print(head)
print(rule)
def paired(a, b):
    """The median of the ratios of runs made in the same round."""
    return st.median(x / y for x, y in zip(a, b))
for clock in ("lockstep", "sim"):
    this = runs[(clock, "this")]
    for fmt in ("none", "csv", "mcap"):
        w = this[fmt]
        m = st.median(w)
        size = f"{int(sizes[fmt]) / secs / 1e6:.2f} MB" if fmt in sizes else ""
        name = "none" if fmt == "none" else f"--record run.{fmt}"
        row = f"| {clock} | {name} | {m:.3f} s ({min(w):.3f}-{max(w):.3f}) | {paired(w, this['none']):.2f} | {size} |"
        if base:
            b = runs[(clock, "baseline")]
            row += f" {st.median(b[fmt]):.3f} s | {paired(b[fmt], b['none']):.2f} | {paired(w, b[fmt]):.2f} |"
        print(row)
def line(which):
    idle, loaded = runs[("idle", which)]["csv"], runs[("loaded", which)]["csv"]
    return (f"idle {st.median(idle):.3f} s ({min(idle):.3f}-{max(idle):.3f}), "
            f"beside stress-ng --cpu 2 {st.median(loaded):.3f} s ({min(loaded):.3f}-{max(loaded):.3f}): "
            f"{st.median(loaded) / st.median(idle):.1f}x")
if ("loaded", "this") in runs:
    print(f"\n2 s of the suspension in lock-step with --record run.csv, medians of "
          f"{len(runs[('idle', 'this')]['csv'])} (recordings byte-identical):")
    print("this: " + line("this"))
    if base:
        print("baseline: " + line("baseline"))
over = {}
for l in open(sys.argv[4]):
    fmt, n = l.split()
    over.setdefault(fmt, []).append(n)
print("\nreal time, 5 s, the supervisor's overruns per run: "
      f"no recording {', '.join(over['none'])}; --record run.mcap {', '.join(over['mcap'])}")
PY
