"""An LQR for the suspension, designed with python-control from the rig's
documented interface, written as a maglev controller file.

    supervisor rig show suspension --json > iface.json
    python3 examples/python/lqr_suspension.py iface.json lqr.toml
    supervisor run --rig suspension --controller lqr.toml

The law, in deviations from the operating point: u = -K y + N (r - r0),
with K the LQR gain of the linearised plant and N the gain that makes the
gap follow the reference in steady state. It prints the closed-loop
poles python-control finds, one per line, which `supervisor run` reports
as the file's continuous closed-loop poles.
"""

import json
import sys

import control
import numpy as np


def main(iface_path, out_path):
    iface = json.load(open(iface_path))
    p = iface["plant"]
    a, b, c = (np.array(p[k], dtype=float) for k in ("a", "b", "c"))
    # Weights: 0.1 mm of gap, 0.05 m/s, 0.5 A and 1 V cost alike.
    q = np.diag([1 / 1e-4**2, 1 / 0.05**2, 1 / 0.5**2])
    r = np.array([[1 / 1.0**2]])
    k, _, poles = control.lqr(a, b, q, r)
    # y = C x with C invertible here: the state feedback in measurements.
    ky = k @ np.linalg.inv(c)
    # N: unit steady-state gain from the reference to the gap.
    closed = a - b @ k
    gap = np.eye(1, a.shape[0])
    n = -1.0 / (gap @ np.linalg.solve(closed, b))[0, 0]
    ins = [m["name"] for m in iface["measurements"]] + [iface["reference"]["name"]]
    units = [m["unit"] for m in iface["measurements"]] + [iface["reference"]["unit"]]
    y0 = [m["operating"] for m in iface["measurements"]] + [iface["reference"]["operating"]]
    cmd = iface["commands"][0]
    d = list(-ky[0]) + [n]
    fmt = lambda v: repr(float(v))
    lst = lambda xs: "[" + ", ".join(xs) + "]"
    with open(out_path, "w") as f:
        f.write(
            f"""format = "maglev-controller"
version = 1

[rig]
kind = "{iface['kind']}"
name = "{iface['rig']}"
control_rate_hz = {fmt(iface['rate_hz'])}

[provenance]
method = "LQR (python-control {control.__version__}) on the linearised plant"

[signals]
inputs = {lst(json.dumps(x) for x in ins)}
input_units = {lst(json.dumps(x) for x in units)}
input_operating = {lst(fmt(x) for x in y0)}
outputs = ["{cmd['name']}"]
output_units = ["{cmd['unit']}"]
output_operating = [{fmt(cmd['operating'])}]

[continuous]
method = "zoh"
d = [{lst(fmt(x) for x in d)}]
"""
        )
    for s in sorted(poles, key=lambda s: (s.real, s.imag)):
        print(f"{float(s.real)!r} {float(s.imag)!r}")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
