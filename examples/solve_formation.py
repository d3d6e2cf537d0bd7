"""Optimal formation for your own object, then a reconfiguration after two faults.

Run:  python examples/solve_formation.py

1. Eq. 2.12: 12 robots under a 15-vertex object (cf. thesis Fig. 2.4).
2. Eq. 3.2: robots 1 and 4 fail; the 10 survivors start from where they are (their mean
   is no longer c_o) and the failed robots are obstacles at distance >= d_r (Eq. 3.1).
3. The same problem through the cvxpy path and the SLSQP baseline, for comparison.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mrs_convex import ConvexPolygon, FormationParams, solve_formation

HERE = Path(__file__).parent


def main() -> None:
    data = json.loads((HERE / "objects" / "fifteen_gon.json").read_text())
    polygon = ConvexPolygon(data["vertices"])
    params = FormationParams()  # Table 2.1: d_r = 0.6 m, w = 0.5

    full = solve_formation(polygon, 12, params=params)
    print(f"12 robots: objective {full.objective:.6f}, violation {full.max_violation:.1e} m,")
    print(f"  start {full.start}, {full.times['total']:.3f} s ({full.backend})")

    failed = [1, 4]  # thesis numbers (1-based)
    rows = [k - 1 for k in failed]
    faulty = full.positions[rows]
    survivors = np.delete(full.positions, rows, axis=0)
    new = solve_formation(polygon, 10, faulty=faulty, params=params, initial=survivors)
    print(f"10 survivors: objective {new.objective:.6f}, violation {new.max_violation:.1e} m,")
    print(f"  start {new.start}, {new.times['total']:.3f} s")

    for method, backend in (("scp", "cvxpy:CLARABEL"), ("slsqp", None)):
        res = solve_formation(polygon, 12, params=params, method=method, backend=backend, starts=5)
        print(f"{method:5} {res.backend:16} 5 starts: objective {res.objective:.6f}"
              f" in {res.times['total']:.3f} s")  # fmt: skip


if __name__ == "__main__":
    main()
