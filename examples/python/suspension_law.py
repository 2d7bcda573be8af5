"""The suspension's built-in controller, eq. (10) of seed 000, as a
controller of one's own: run in control-proc's place, it commands the very
same voltages, so a lock-step recording is the built-in's byte for byte.

    supervisor design --rig suspension --out k.toml
    supervisor run --rig suspension --clock lockstep --duration 2 \\
        --controller-cmd 'python3 examples/python/suspension_law.py k.toml'

The gains come from the law file (`[law] k, kv, ki`), the operating point
(X0, I0, E0) and the control rate from the rig's interface, as the
built-in law takes them.
"""

import os
import sys
import tomllib

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "python"))
import maglev_controller  # noqa: E402


def main():
    if len(sys.argv) != 2:
        raise SystemExit("usage: suspension_law.py LAW.toml (from `supervisor design --rig suspension --out`)")
    with open(sys.argv[1], "rb") as f:
        law = tomllib.load(f)["law"]
    k, kv, ki = law["k"], law["kv"], law["ki"]
    stack = maglev_controller.Stack()
    iface = stack.interface
    x0 = iface["measurements"][0]["operating"]
    i0 = iface["measurements"][2]["operating"]
    e0 = iface["commands"][0]["operating"]
    # The law runs on every n-th measurement and holds its voltage between.
    every = round(stack.contract["sample_rate_hz"] / iface["rate_hz"])
    held = 0.0

    def step(m, drive, c):
        nonlocal held
        c.reference_m = drive.reference_m
        x, v, i, xr = m.gap_m, m.velocity_m_s, m.current_a, drive.reference_m
        if not all(map(_finite, (x, v, i, xr))):
            c.voltage_v, c.safe = 0.0, 1
            return
        if m.seq % every == 0:
            # In the order the Rust law adds them, for the same rounding.
            r = xr / x0
            held = k * (x - xr) + kv * v + ki * (i0 * r - i) + e0 * r
        c.voltage_v = held

    maglev_controller.run(step, stack)


def _finite(v):
    return v == v and v not in (float("inf"), float("-inf"))


if __name__ == "__main__":
    main()
