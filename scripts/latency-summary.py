#!/usr/bin/env python3
"""One line from a `supervisor latency --json-out` report: the misses over
every loop and hop, and control.wakeup's and sensor_to_controller's p99
and max. Used by monitor-effect.sh and zenoh-cost.sh."""
import json
import sys

r = json.load(open(sys.argv[1]))
loops = {f"{l}.{k}": v for l, d in r["loops"].items() for k, v in d.items()}
stats = {**loops, **r["hops"]}
miss = sum(v.get("misses", 0) for v in stats.values())
w, s = loops["control.wakeup"], r["hops"]["sensor_to_controller"]
print(f"misses={miss} control.wakeup p99={w['p99_us']:.0f}us max={w['max_us']:.0f}us "
      f"sensor_to_controller p99={s['p99_us']:.0f}us max={s['max_us']:.0f}us")
