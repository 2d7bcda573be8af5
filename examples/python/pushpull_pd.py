"""A PD controller of one's own for the push-pull axis, designed from the
rig's interface alone: the linearised plant's unstable pole and current
gain give the gains that place the rotor's poles at 60 Hz, damping 0.7.

    supervisor run --rig pushpull --clock lockstep --duration 1 \\
        --controller-cmd 'python3 examples/python/pushpull_pd.py'

Magnet p pulls the rotor towards +x, magnet n towards -x: a differential
current d around the bias, i_p = Ib - d and i_n = Ib + d, pulls it back.
"""

import math
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "python"))
import maglev_controller  # noqa: E402

WN = 2 * math.pi * 60.0
ZETA = 0.7
# The derivative's first-order filter.
DERIVATIVE_HZ = 800.0


def main():
    stack = maglev_controller.Stack()
    iface = stack.interface
    a, c = iface["plant"]["a"], iface["plant"]["c"]
    # x'' = a10 x + (a12 i_p + a13 i_n): with i = Ib -/+ d, x'' = a10 x - b d.
    a10, b = a[1][0], a[1][2] - a[1][3]
    kp = (a10 + WN * WN) / b
    kd = 2 * ZETA * WN / b
    gain = c[0][0]
    y0 = iface["measurements"][0]["operating"]
    p, n = iface["commands"]
    bias = p["operating"]
    ts = 1.0 / iface["rate_hz"]
    alpha = 1.0 - math.exp(-2 * math.pi * DERIVATIVE_HZ * ts)
    state = {"x": None, "v": 0.0}

    def step(m, drive, cmd):
        x = (m.x_m - y0) / gain
        if state["x"] is not None:
            state["v"] += alpha * ((x - state["x"]) / ts - state["v"])
        state["x"] = x
        d = kp * x + kd * state["v"]
        cmd.current_p_a = min(max(bias - d, p["min"]), p["max"])
        cmd.current_n_a = min(max(bias + d, n["min"]), n["max"])
        cmd.bias_p_a = bias
        cmd.reference_m = math.nan

    maglev_controller.run(step, stack)


if __name__ == "__main__":
    main()
