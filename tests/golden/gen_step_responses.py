#!/usr/bin/env python3
"""Golden closed-loop step responses from python-control for
tests/time_response_golden.rs.

Regenerate with (from the crate root):

    python3 tests/golden/gen_step_responses.py

which writes tests/golden/step_responses.json. Deterministic; needs
python-control >= 0.10 and numpy.

Each case is a rational controller C and plant P (transfer functions in
descending powers of s). python-control closes the four loops the Rust
report gives, T = CP/(1+CP) (reference -> y), S = 1/(1+CP) (output
disturbance -> y), PS = P/(1+CP) (input disturbance -> y) and
CS = C/(1+CP) (reference -> u), converts each to state space and takes
control.step_response on t = k*dt, k = 0..steps (exact for a step input:
the input is constant between samples). Every 10th sample is stored, with
control.step_info of T (RiseTime, SettlingTime, Overshoot, Peak, PeakTime;
python-control reads them off the samples, without interpolation).
"""

import json
import os

import control
import numpy as np

CASES = [
    {
        "name": "pi_unstable_short_period",
        "c": ([0.6, 2.0], [1.0, 0.0]),
        "p": ([25.0, 12.0], [1.0, 2.2, -17.0]),
        "t_final": 6.0,
        "dt": 1e-3,
    },
    {
        "name": "pi_lead_third_order",
        "c": ([0.8 * 1.0 / 2.0, 0.8 * 1.0 + 1.5 / 2.0, 1.5], [1.0 / 20.0, 1.0, 0.0]),
        "p": ([40.0], [1.0, 9.0, 26.0, 24.0]),
        "t_final": 10.0,
        "dt": 2e-3,
    },
    {
        "name": "lead_on_light_resonance",
        "c": ([2.0, 4.0], [0.05, 1.0]),
        "p": ([9.0], [1.0, 0.3, 9.0]),
        "t_final": 12.0,
        "dt": 2e-3,
    },
    {
        "name": "pid_double_integrator",
        "c": ([0.02 * 4.0 + 3.0, 4.0 + 1.0 * 0.02, 1.0], [0.02, 1.0, 0.0]),
        "p": ([1.0], [1.0, 0.0, 0.0]),
        "t_final": 12.0,
        "dt": 1e-3,
    },
]

STORE_EVERY = 10


def response(sys, t):
    out = control.step_response(control.ss(sys), T=t)
    return np.asarray(out.outputs, dtype=float).reshape(-1)


def main():
    records = []
    for case in CASES:
        c = control.tf(*case["c"])
        p = control.tf(*case["p"])
        loops = {
            "t": control.feedback(c * p, 1),
            "s": control.feedback(1, c * p),
            "ps": control.feedback(p, c),
            "cs": control.feedback(c, p),
        }
        steps = int(round(case["t_final"] / case["dt"]))
        t = np.arange(steps + 1) * case["dt"]
        stored = {}
        for key, sys in loops.items():
            stored[key] = response(sys, t)[::STORE_EVERY].tolist()
        info = control.step_info(loops["t"], T=t)
        records.append(
            {
                "name": case["name"],
                "c": {"num": case["c"][0], "den": case["c"][1]},
                "p": {"num": case["p"][0], "den": case["p"][1]},
                "t_final": case["t_final"],
                "dt": case["dt"],
                "store_every": STORE_EVERY,
                "responses": stored,
                "step_info": {k: float(info[k]) for k in
                              ["RiseTime", "SettlingTime", "Overshoot", "Peak", "PeakTime"]},
                "poles_t": sorted([[float(z.real), float(z.imag)]
                                   for z in control.poles(loops["t"])]),
            }
        )
    out = {
        "generator": "tests/golden/gen_step_responses.py",
        "python_control": control.__version__,
        "numpy": np.__version__,
        "cases": records,
    }
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "step_responses.json")
    with open(path, "w") as f:
        json.dump(out, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()
