"""Chapter 4 figure computed from the force laws alone: Fig. 4.1 (Eq. 4.1-4.3).

The transport figures (4.2-4.5) and chapter 5 live in ``figs_ch4_5.py``.
"""

from __future__ import annotations

import numpy as np

from .context import Context
from .draw import COLORS, arrow, draw_object, draw_obstacles, draw_robots, finish_axes, new_figure
from .registry import Checks, FigureResult, figure, require


@figure("fig_4_1", scenario="fig_4_1.toml")
def fig_4_1(ctx: Context) -> FigureResult:
    """Fig. 4.1: the MRS as one rigid body; attraction at c_o plus repulsions on robots."""
    iapf = require("mrs_convex.iapf", "transport_forces")
    sc = ctx.load_scenario("fig_4_1")
    if sc.kind != "transport" or sc.robots is None:
        raise ValueError("fig_4_1.toml: expected kind = 'transport' with robots.positions")
    par = sc.transport
    # as run_scenario does: the MRS is placed on the first waypoint
    offset = sc.waypoints[0].position - sc.polygon.centroid
    poly = sc.polygon.translated(offset)
    q_all = sc.robots + offset
    ids = [k for k in range(1, len(q_all) + 1) if k not in sc.failed]
    q = q_all[[k - 1 for k in ids]]
    labels = [o.label for o in sc.obstacles] + [f"robot {k}" for k in sc.failed]
    obs = np.array([o.position for o in sc.obstacles] + [q_all[k - 1] for k in sc.failed])
    c_o, c_d = poly.centroid, sc.waypoints[-1].position
    f = iapf.transport_forces(c_o, c_d, q, obs, par)

    fig, (ax, bx) = new_figure(12.5, 5.4, ncols=2)
    draw_object(ax, poly.vertices)
    draw_obstacles(ax, obs[: len(sc.obstacles)], labels[: len(sc.obstacles)], rho_o=par.rho_o)
    draw_robots(ax, q_all, range(1, len(q_all) + 1), failed=sc.failed, radius=sc.formation.r)
    ax.plot(
        *c_d, "*", ms=14, color="tab:green", label=f"goal $c_d$ (waypoint {sc.waypoints[-1].label})"
    )
    ax.plot(*c_o, "x", ms=10, mew=2, color="black", label="$c_o$")
    mags = [float(np.linalg.norm(f.att))] + [float(np.linalg.norm(r)) for r in f.rep]
    scale = 1.6 / max(mags)
    arrow(
        ax,
        c_o,
        f.att * scale,
        color=COLORS["att"],
        label=rf"$F_{{att}}(c_o)$ (Eq. 4.1): {mags[0]:.1f} m/s",
    )
    first = True
    for i in range(len(ids)):
        if np.linalg.norm(f.rep[i]) > 0:
            arrow(
                ax,
                q[i],
                f.rep[i] * scale,
                color=COLORS["rep_o1"],
                label=r"$F_{rep,h_i}$ on robots in range (Eq. 4.2)" if first else None,
            )
            ax.annotate(
                f"{np.linalg.norm(f.rep[i]):.1f}",
                q[i] + f.rep[i] * scale * 1.08,
                fontsize=8,
                color=COLORS["rep_o1"],
            )
            first = False
    arrow(
        ax,
        c_o,
        f.total * scale,
        color=COLORS["total"],
        lw=2.6,
        label=rf"$F_{{object}}$ (Eq. 4.3): {np.linalg.norm(f.total):.1f} m/s"
        rf" (command capped at {par.v_max:g})",
    )
    finish_axes(ax, f"(a) forces on the MRS (arrows {scale:.3f} m per m/s)")
    ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.12), fontsize=8, ncol=2)
    # (b) tip to tail at c_o
    tip = np.zeros(2)
    arrow(bx, tip, f.att, color=COLORS["att"], label="$F_{att}$")
    tip = tip + f.att
    for i, k in enumerate(ids):
        if np.linalg.norm(f.rep[i]) > 0:
            arrow(bx, tip, f.rep[i], color=COLORS["rep_o1"])
            bx.annotate(f"robot {k}", tip + f.rep[i] / 2, fontsize=8, color=COLORS["rep_o1"])
            tip = tip + f.rep[i]
    arrow(bx, np.zeros(2), f.total, color=COLORS["total"], lw=2.6, label="$F_{object}$")
    finish_axes(bx, "(b) tip to tail at $c_o$ (m/s): attraction + repulsions = resultant")
    bx.set_xlabel("$F_x$ (m/s)")
    bx.set_ylabel("$F_y$ (m/s)")
    bx.legend(loc="lower right", fontsize=8)
    fig.suptitle("Fig. 4.1 - resultant forces on an MRS in an IAPF potential field", fontsize=11)

    checks = Checks()
    err = float(np.linalg.norm(f.att + f.rep.sum(axis=0) - f.total))
    checks.add(
        "resultant_is_eq_4_3",
        err < 1e-9 and float(np.linalg.norm(tip - f.total)) < 1e-9,
        f"|F_att + sum F_rep - F_object| = {err:.1e} m/s",
    )
    att_err = float(np.linalg.norm(f.att - par.k_att * (c_d - c_o)))
    checks.add(
        "attraction_is_eq_4_1_at_centroid",
        att_err < 1e-9 and par.k_att == 15.0,
        f"F_att = k_att (c_d - c_o), k_att = {par.k_att} (Table 4.1)",
    )
    dist = np.linalg.norm(q[:, None] - obs[None], axis=-1)
    in_range = dist <= par.rho_o
    active = np.linalg.norm(f.rep, axis=1) > 0
    checks.add(
        "repulsion_only_on_robots_in_range",
        np.array_equal(active, in_range.any(axis=1)) and active.any() and not active.all(),
        f"robots in range: {[k for k, a in zip(ids, active, strict=True) if a]}; "
        f"out of range: {[k for k, a in zip(ids, active, strict=True) if not a]}",
    )
    shift = c_d - c_o
    ok_dir = []
    for i in range(len(ids)):
        for j in range(len(obs)):
            if in_range[i, j]:
                o1, o2 = f.rep_o1[i, j], f.rep_o2[i, j]
                rho = dist[i, j]
                rho_att = float(np.linalg.norm(shift))
                gap = 1 / rho - 1 / par.rho_o
                e1 = par.k_rep_o * gap * rho_att**par.n / rho**2 * (q[i] - obs[j]) / rho
                e2 = par.n / 2 * par.k_rep_o * gap**2 * rho_att ** (par.n - 1) * shift / rho_att
                ok_dir.append(np.allclose(o1, e1, rtol=1e-9) and np.allclose(o2, e2, rtol=1e-9))
    checks.add(
        "repulsions_are_eq_4_2",
        bool(ok_dir) and all(ok_dir),
        f"{len(ok_dir)} robot-obstacle pairs: o1 away from the obstacle, o2 along c_d - c_o",
    )
    cmd = float(np.linalg.norm(f.command))
    checks.add(
        "common_velocity_capped",
        abs(cmd - min(np.linalg.norm(f.total), par.v_max)) < 1e-9,
        f"|v| = {cmd:.2f} m/s for every robot (v_max = {par.v_max:g})",
    )
    return FigureResult(
        fig,
        checks,
        scenario="fig_4_1.toml",
        metrics={"F_att": f.att, "F_rep": f.rep, "F_object": f.total},
    )
