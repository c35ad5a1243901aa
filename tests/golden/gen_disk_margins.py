#!/usr/bin/env python3
"""Golden disk margins from python-control for tests/disk_margins.rs.

Regenerate with (from the crate root, after gen_python_control.py):

    python3 tests/golden/gen_disk_margins.py

which writes tests/golden/disk_margins.json. Deterministic; needs
python-control >= 0.10.2 (control.disk_margins), numpy and scipy.

For every closed-loop stable loop of tests/golden/python_control.json and
each skew in SKEWS, python-control's own function gives the disk margin
vs frequency, control.disk_margins(L, omega, skew, returnall=True): DM (the
disk size alpha = 1/|S + (skew - 1)/2|), DGM (dB, python-control's
min(1/gamma_min, gamma_max)) and DPM (deg). It only samples the omega it is
given, so the infimum of DM is found here as the M_s peak is in
gen_python_control.py: a 200000-point log grid over the loop's corners
+- 4 decades, the 5 smallest local minima polished by
scipy.optimize.minimize_scalar (bounded, ln w, xatol 1e-12) calling
control.disk_margins at one frequency, and the limits w -> 0 and w -> inf
(where |S + c| -> |c| with an integrator, |1 + c| for L -> 0). The record
holds alpha, its frequency (null: approached as w -> inf; 0.0: at w = 0)
and python-control's DGM and DPM at that frequency (null for inf).

python-control's DPM is 90 deg whenever gamma_max is infinite, whatever the
skew, and inf when the unit circle never leaves the disk; waterbed's phase
margin is arccos of the same expression (180 deg in the latter case), so
the Rust test compares DPM only where it is finite and gamma_max is too.
"""

import json
import math
import os
import sys

import control
import numpy as np
import scipy.optimize

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import gen_python_control  # noqa: E402  (the golden loops' own helpers)
from gen_python_control import clean, loop_tf  # noqa: E402

SKEWS = [0.0, 0.5, -0.5]
GRID_POINTS = 200_000
HERE = os.path.dirname(os.path.abspath(__file__))
SOURCE = os.path.join(HERE, "python_control.json")
OUT = os.path.join(HERE, "disk_margins.json")


def corners(blocks):
    """The loop's corners (gen_python_control's), 1 rad/s for a loop with none."""
    return gen_python_control.corners(blocks) or [1.0]


def disk_at(L, w, skew):
    dm, dgm, dpm = control.disk_margins(L, np.atleast_1d(np.asarray(w, dtype=float)), skew=skew,
                                        returnall=True)
    return dm, dgm, dpm


def infimum(L, blocks, skew):
    """inf over w of python-control's DM, where, and its DGM and DPM there."""
    c = corners(blocks)
    lo, hi = min(c) / 1e4, max(c) * 1e4
    x = np.linspace(math.log(lo), math.log(hi), GRID_POINTS)
    dm, _, _ = disk_at(L, np.exp(x), skew)
    interior = np.where((dm[1:-1] <= dm[:-2]) & (dm[1:-1] <= dm[2:]))[0] + 1
    cands = list(interior[np.argsort(dm[interior])][:5])
    cands.append(int(np.argmin(dm)))
    best_a, best_w = math.inf, None
    for k in set(cands):
        a, b = x[max(k - 1, 0)], x[min(k + 1, len(x) - 1)]
        r = scipy.optimize.minimize_scalar(
            lambda t: disk_at(L, [math.exp(t)], skew)[0][0],
            bounds=(a, b), method="bounded", options={"xatol": 1e-12})
        v, wk = float(r.fun), math.exp(r.x)
        if dm[k] < v:
            v, wk = float(dm[k]), math.exp(x[k])
        if v < best_a:
            best_a, best_w = v, wk
    # Limits: |S + c| -> |c| as w -> 0 with an integrator (L(0) finite
    # otherwise: evaluated), |1 + c| as w -> inf (strictly proper).
    cc = 0.5 * (skew - 1.0)
    den0 = np.prod([np.polyval(d, 0.0) for _, d in blocks])
    num0 = np.prod([np.polyval(n, 0.0) for n, _ in blocks])
    if den0 != 0.0:
        v0 = 1.0 / abs(1.0 / (1.0 + num0 / den0) + cc)
    else:
        v0 = 1.0 / abs(cc) if cc != 0.0 else math.inf
    if v0 < best_a:
        best_a, best_w = v0, 0.0
    vinf = 1.0 / abs(1.0 + cc)
    if vinf < best_a:
        best_a, best_w = vinf, None
    at = best_w if best_w is not None else hi
    _, dgm, dpm = disk_at(L, [max(at, 1e-300)], skew)
    return best_a, best_w, float(dgm[0]), float(dpm[0])


def main():
    with open(SOURCE) as f:
        src = json.load(f)
    out_loops = []
    for case in src["loops"]:
        if not case["closed_loop_stable"]:
            continue
        blocks = [(np.asarray(b["tf"]["num"], float), np.asarray(b["tf"]["den"], float))
                  for b in case["loop"]["blocks"]]
        L = loop_tf(blocks)
        disks = []
        for skew in SKEWS:
            alpha, freq, dgm, dpm = infimum(L, blocks, skew)
            disks.append({"skew": skew, "alpha": alpha, "freq": freq,
                          "dgm_db": clean(dgm), "dpm_deg": clean(dpm)})
        out_loops.append({"name": case["name"], "loop": case["loop"], "disks": disks})
    out = {
        "generator": "tests/golden/gen_disk_margins.py",
        "command": "python3 tests/golden/gen_disk_margins.py",
        "python_control_version": control.__version__,
        "numpy_version": np.__version__,
        "skews": SKEWS,
        "grid_points": GRID_POINTS,
        "loops": out_loops,
    }
    with open(OUT, "w") as f:
        json.dump(out, f, indent=1)
        f.write("\n")
    print(f"wrote {OUT}: {len(out_loops)} loops x {len(SKEWS)} skews")


if __name__ == "__main__":
    main()
