"""Where the free-swimming fish sits in Strouhal number, and which terms put it there.

Steady straight swimming (``biofish_pin.tasks.swim.analysis.steady_swim``) over tail-beat frequency
and amplitude, then ablations of the head's sway/yaw damping and added mass and of the fin's
virtual mass.  Prints a JSON document (``docs/physics.md`` quotes it).

    python scripts/strouhal_analysis.py > strouhal.json
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np

from biofish_pin.hydro import load_hydro_params
from biofish_pin.tasks.swim.analysis import steady_swim

SWAY, YAW = 1, 5  # body-frame v and r in the 6-vectors of the link coefficients


def base_scaled(params, *, damping: float = 1.0, added_mass: float = 1.0):
    """The head link's sway and yaw damping and/or added mass times a factor."""
    head = params.links[0]
    dl, dq = np.array(head.linear_damping), np.array(head.quadratic_damping)
    ma = np.array(head.added_mass)
    for i in (SWAY, YAW):
        dl[i] *= damping
        dq[i] *= damping
        ma[i, :] *= np.sqrt(added_mass)
        ma[:, i] *= np.sqrt(added_mass)
    new = dataclasses.replace(head, linear_damping=dl, quadratic_damping=dq, added_mass=ma)
    return dataclasses.replace(params, links=(new, *params.links[1:]))


def main() -> None:
    base = load_hydro_params()
    out: dict = {"sweep": [], "ablations": []}
    for f in (1.0, 1.5, 2.0, 2.5):
        for amp in (0.03, 0.05):
            out["sweep"].append(steady_swim(f, amp).as_dict())
    cases = {
        "baseline": base,
        "head sway/yaw damping x4": base_scaled(base, damping=4.0),
        "head sway/yaw added mass x4": base_scaled(base, added_mass=4.0),
        "fin virtual mass x2": dataclasses.replace(
            base, fin=dataclasses.replace(base.fin, mass_factor=2.0 * base.fin.mass_factor)
        ),
    }
    for name, params in cases.items():
        d = steady_swim(1.5, 0.05, params=params).as_dict()
        out["ablations"].append(dict(case=name, **d))
    print(json.dumps(out, indent=1, default=float))


if __name__ == "__main__":
    main()
