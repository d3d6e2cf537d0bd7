"""Chapter 3 figures computed from the force laws alone (no simulation).

* Fig. 3.1 -- every IAPF component on one robot (Eq. 3.6, 3.9, 3.10, 3.11).
* Fig. 3.4 -- the candidate temporary targets P1, P2 of Sec. 3.4 (Eq. 3.12-3.13).
* Fig. 3.7 -- the flow chart of Sec. 3.6, drawn from the package's conditions.

The scenario figures of chapter 3 (3.2, 3.3, 3.5, 3.6, 3.8-3.12) live in ``figs_ch3.py``.
"""

from __future__ import annotations

import numpy as np

from .context import Context
from .draw import (
    COLORS,
    arrow,
    draw_object,
    draw_obstacles,
    draw_robots,
    finish_axes,
    flow_box,
    flow_link,
    new_figure,
)
from .registry import Checks, FigureResult, figure, require

__all__ = ["inner_polygon"]


def inner_polygon(normals: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Vertices of ``{p : normals @ p >= offsets}`` for consecutive edge lines (an erosion).

    Each vertex is the intersection of two consecutive shifted edge lines; valid while the
    erosion is smaller than the inradius.
    """
    k = len(offsets)
    out = np.empty((k, 2))
    for j in range(k):
        a = np.array([normals[j - 1], normals[j]])
        out[j] = np.linalg.solve(a, np.array([offsets[j - 1], offsets[j]]))
    return out


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _parallel(v: np.ndarray, ref: np.ndarray) -> float:
    """cos of the angle between v and ref (1 = same direction)."""
    return float(np.dot(_unit(v), _unit(ref)))


def _snapshot(ctx: Context, name: str) -> tuple:
    """The mover (robot 1), its target and what it avoids, from a reconfiguration file."""
    sc = ctx.load_scenario(name)
    if sc.kind != "reconfiguration" or sc.targets is None:
        raise ValueError(f"{name}.toml: expected kind = 'reconfiguration' with reposition.targets")
    q_all = sc.robots
    failed = set(sc.failed)
    survivors = [k for k in range(1, len(q_all) + 1) if k not in failed]
    mover = survivors[0]
    target = sc.targets[0]
    # what the mover avoids (reposition convention): environment obstacles, failed robots,
    # and the waiting survivors
    labels = [o.label for o in sc.obstacles]
    centres = [o.position for o in sc.obstacles]
    for k in range(1, len(q_all) + 1):
        if k != mover:
            labels.append(f"robot {k}")
            centres.append(q_all[k - 1])
    return sc, mover, q_all, target, labels, np.array(centres)


@figure("fig_3_1", scenario="fig_3_1.toml")
def fig_3_1(ctx: Context) -> FigureResult:
    """Fig. 3.1: the IAPF components on one robot, and their sum (Eq. 3.11)."""
    iapf = require("mrs_convex.iapf", "robot_forces")
    sc, mover, q_all, goal, labels, obs = _snapshot(ctx, "fig_3_1")
    poly, par = sc.polygon, sc.reposition
    q = q_all[mover - 1]
    c_o = poly.centroid
    f = iapf.robot_forces(q, goal, poly, obs, par)
    comps = {
        "att": (f.att, r"$F_{att}$ (Eq. 3.6)"),
        "rep_o1": (f.rep_o1.sum(axis=0), r"$F_{rep.o1}$ away from obstacle (Eq. 3.9)"),
        "rep_o2": (f.rep_o2.sum(axis=0), r"$F_{rep.o2}$ toward target (Eq. 3.9)"),
        "rep_e1": (f.rep_e1, r"$F_{rep.e1}$ edge, toward $c_o$ (Eq. 3.10)"),
        "rep_e2": (f.rep_e2, r"$F_{rep.e2}$ edge, toward target (Eq. 3.10)"),
    }
    mags = {k: float(np.linalg.norm(v)) for k, (v, _) in comps.items()}
    total = f.total

    fig, (ax, bx) = new_figure(12.0, 5.6, ncols=2)
    draw_object(ax, poly.vertices)
    normals, offsets = poly.shrunk(par.rho_e)
    inner = inner_polygon(normals, offsets)
    ax.plot(
        *np.vstack([inner, inner[:1]]).T,
        ls="--",
        lw=0.8,
        color=COLORS["object_edge"],
        label=rf"edge range $\rho_e$ = {par.rho_e} m",
    )
    env = [i for i, lab in enumerate(labels) if not lab.startswith("robot ")]
    draw_obstacles(ax, obs[env], [labels[i] for i in env], rho_o=par.rho_o)
    draw_robots(
        ax, q_all, range(1, len(q_all) + 1), failed=sc.failed, radius=sc.formation.r, zorder=9
    )
    ax.plot(*goal, "*", ms=13, color="tab:green", label=f"target of robot {mover}")
    ax.plot(*c_o, "x", ms=10, mew=2, color="black", label="$c_o$")
    scale = 0.85 / max(mags.values())  # m per (m/s)
    min_len = 0.28
    for key, (vec, lab) in comps.items():
        length = mags[key] * scale
        shown = vec * scale if length >= min_len else _unit(vec) * min_len
        extra = "" if length >= min_len else ", not to scale"
        arrow(ax, q, shown, color=COLORS[key], label=f"{lab}: {mags[key]:.2f} m/s{extra}")
    arrow(
        ax,
        q,
        total * scale,
        color=COLORS["total"],
        lw=2.6,
        label=rf"resultant $F$ (Eq. 3.11): {np.linalg.norm(total):.2f} m/s",
    )
    box = np.vstack([poly.vertices, q + total * scale, obs[env]])
    ax.set_xlim(box[:, 0].min() - 0.15, box[:, 0].max() + 0.15)
    ax.set_ylim(box[:, 1].min() - 0.15, box[:, 1].max() + 0.15)
    finish_axes(ax, f"(a) forces on robot {mover} (arrows {scale:.3f} m per m/s)")
    ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.12), fontsize=7.5, ncol=2)

    # (b) tip to tail, to scale: the components add up to the resultant
    tip = np.zeros(2)
    for key, (vec, lab) in comps.items():
        arrow(bx, tip, vec, color=COLORS[key], label=lab.split(" (")[0])
        tip = tip + vec
    arrow(bx, np.zeros(2), total, color=COLORS["total"], lw=2.6, label="resultant $F$")
    bx.plot(0, 0, "o", color=COLORS["robot"], mec="black", ms=9)
    bx.annotate(f"robot {mover}", (0.3, 0.3), fontsize=9)
    finish_axes(bx, "(b) components tip to tail (m/s): their sum is the resultant")
    bx.set_xlabel("$F_x$ (m/s)")
    bx.set_ylabel("$F_y$ (m/s)")
    bx.legend(loc="lower left", fontsize=8)
    fig.suptitle("Fig. 3.1 - potential forces on a robot in the IAPF potential field", fontsize=11)

    # -- checks: the drawn vectors against the equations, written out here --------------
    checks = Checks()
    checks.add(
        "all_five_components_act",
        min(mags.values()) > 0,
        ", ".join(f"|{k}| = {v:.3g}" for k, v in mags.items()),
    )
    s = sum(v for v, _ in comps.values())
    err = float(np.linalg.norm(s - total))
    err_tip = float(np.linalg.norm(tip - total))
    checks.add(
        "arrows_sum_to_resultant",
        err < 1e-9 and err_tip < 1e-9,
        f"|sum - F| = {err:.1e}, tip-to-tail end vs resultant {err_tip:.1e} m/s",
    )
    rho_att = float(np.linalg.norm(goal - q))
    to_goal = goal - q
    j = int(np.argmin(np.linalg.norm(obs - q, axis=1)))
    rho = float(np.linalg.norm(q - obs[j]))
    gap = 1 / rho - 1 / par.rho_o
    n = par.n
    o1 = par.k_rep_o * gap * rho_att**n / rho**2 * _unit(q - obs[j])
    o2 = n / 2 * par.k_rep_o * gap**2 * rho_att ** (n - 1) * _unit(to_goal)
    rho_e = float(min(poly.signed_distances(q)))
    gap_e = 1 / rho_e - 1 / par.rho_e
    e1 = par.k_rep_e * gap_e * rho_att**n / rho_e**2 * _unit(c_o - q)
    e2 = n / 2 * par.k_rep_e * gap_e**2 * rho_att ** (n - 1) * _unit(to_goal)
    expect = {"att": par.k_att * to_goal, "rep_o1": o1, "rep_o2": o2, "rep_e1": e1, "rep_e2": e2}
    direction = {
        "att": to_goal,
        "rep_o1": q - obs[j],
        "rep_o2": to_goal,
        "rep_e1": c_o - q,
        "rep_e2": to_goal,
    }
    what = {
        "att": "toward the target",
        "rep_o1": f"away from obstacle {labels[j]}",
        "rep_o2": "toward the target",
        "rep_e1": "toward c_o",
        "rep_e2": "toward the target",
    }
    for key, (vec, _) in comps.items():
        cos = _parallel(vec, direction[key])
        rel = float(np.linalg.norm(vec - expect[key]) / np.linalg.norm(expect[key]))
        checks.add(
            f"{key}_matches_equation",
            cos > 1 - 1e-12 and rel < 1e-9,
            f"{what[key]}: cos = {cos:.12f}; rel. error vs equation {rel:.1e}",
        )
    in_range = [labels[i] for i in range(len(obs)) if np.linalg.norm(obs[i] - q) <= par.rho_o]
    checks.add(
        "only_obstacle_in_range_repels",
        in_range == [labels[j]],
        f"in rho_o = {par.rho_o} m: {in_range}; rho = {rho:.3f} m, rho_e' = {rho_e:.3f} m",
    )
    cmd = float(np.linalg.norm(f.command))
    checks.add(
        "command_is_capped_resultant",
        abs(cmd - min(float(np.linalg.norm(total)), par.v_max)) < 1e-9,
        f"|command| = {cmd:.3f} m/s = min(|F|, v_max = {par.v_max})",
    )
    return FigureResult(
        fig,
        checks,
        scenario="fig_3_1.toml",
        metrics={"magnitudes": mags, "resultant": float(np.linalg.norm(total))},
    )


@figure("fig_3_4", scenario="fig_3_4.toml")
def fig_3_4(ctx: Context) -> FigureResult:
    """Fig. 3.4: candidate temporary targets P1, P2 = Q_o +- rho_o u (Eq. 3.12-3.13)."""
    iapf = require("mrs_convex.iapf", "candidate_targets", "choose_temporary_target")
    sc, mover, q_all, goal, labels, obs = _snapshot(ctx, "fig_3_4")
    poly, par = sc.polygon, sc.reposition
    q = q_all[mover - 1]
    c_o = poly.centroid
    choice = iapf.choose_temporary_target(q, goal, poly, obs, par)
    j = int(choice.involved[0]) if choice.involved.size else 0
    q_o = obs[j]
    p1, p2 = iapf.candidate_targets(q, goal, q_o, par.rho_o)
    forces = iapf.robot_forces(q, goal, poly, obs, par)

    fig, ax = new_figure(10.2, 6.4)
    draw_object(ax, poly.vertices)
    env = [i for i, lab in enumerate(labels) if not lab.startswith("robot ")]
    draw_obstacles(ax, obs[env], [labels[i] for i in env], rho_o=par.rho_o)
    draw_robots(ax, q_all, range(1, len(q_all) + 1), failed=sc.failed, radius=sc.formation.r)
    ax.plot(
        [q[0], goal[0]],
        [q[1], goal[1]],
        ls=":",
        color="tab:green",
        lw=1.4,
        label=r"$\vec{Q_h Q_d}$ robot $\to$ target",
    )
    ax.plot(*goal, "*", ms=14, color="tab:green", label="$Q_d$ target")
    ax.plot(
        [p1[0], p2[0]],
        [p1[1], p2[1]],
        color="tab:purple",
        lw=1.2,
        label=r"diameter $\perp \vec{Q_hQ_d}$",
    )
    u = (p1 - q_o) / par.rho_o
    arrow(ax, q_o, 0.35 * u, color="tab:purple", lw=1.6, label=r"$\hat u$ (Eq. 3.13)")
    for name, p in (("P_1", p1), ("P_2", p2)):
        k = int(np.argmin(np.linalg.norm(choice.candidates - p, axis=1)))
        feas = bool(choice.feasible[k])
        chosen = choice.chosen == k
        ax.plot(*p, "D", ms=9, mfc="tab:purple" if feas else "white", mec="tab:purple", mew=1.5)
        note = "chosen (closest to $c_o$)" if chosen else ("feasible" if feas else "infeasible")
        if not feas and not bool(poly.contains(p)):
            note += ": outside the object"
        ax.annotate(
            f"${name}$ {note}",
            p + (np.array([0.1, 0.06]) if name == "P_1" else np.array([0.1, -0.2])),
            fontsize=9,
            color="tab:purple",
        )
    if choice.target is not None:
        ax.annotate(
            "",
            choice.target,
            q,
            arrowprops={"arrowstyle": "-|>", "color": "tab:blue", "ls": "--", "lw": 1.3},
        )
    ax.annotate("$Q_h$", q + np.array([-0.3, 0.12]), fontsize=10)
    ax.annotate("$Q_o$", q_o + np.array([-0.28, -0.2]), fontsize=10)
    ax.plot(*c_o, "x", ms=10, mew=2, color="black", label="$c_o$")
    finish_axes(ax, "Fig. 3.4 - candidate temporary targets $P_1$, $P_2$ (Eq. 3.12-3.13)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)

    checks = Checks()
    d = goal - q
    u_eq = (d / np.linalg.norm(d)) @ np.array([[0.0, 1.0], [-1.0, 0.0]])  # Eq. 3.13 as written
    checks.add(
        "robot_in_obstacle_range",
        labels[j] == "A" and choice.involved.size >= 1,
        f"involved (Step 1): {[labels[int(i)] for i in choice.involved]}; "
        f"|Q_h - Q_o| = {np.linalg.norm(q - q_o):.3f} m <= rho_o = {par.rho_o}",
    )
    e1 = float(np.linalg.norm(p1 - (q_o + par.rho_o * u_eq)))
    e2 = float(np.linalg.norm(p2 - (q_o - par.rho_o * u_eq)))
    checks.add(
        "candidates_are_eq_3_12",
        max(e1, e2) < 1e-12,
        f"|P1 - (Q_o + rho_o u)| = {e1:.1e}, |P2 - (Q_o - rho_o u)| = {e2:.1e}",
    )
    perp = float(abs(np.dot(p1 - p2, d)) / np.linalg.norm(d))
    checks.add(
        "diameter_perpendicular_to_path",
        perp < 1e-12 and abs(float(np.linalg.norm(p1 - p2)) - 2 * par.rho_o) < 1e-12,
        f"|(P1 - P2) . unit(Q_hQ_d)| = {perp:.1e}; |P1 - P2| = {np.linalg.norm(p1 - p2):.3f} m",
    )
    seg_t = float(np.dot(q_o - q, d) / np.dot(d, d))
    off = float(abs(np.cross(np.append(d, 0), np.append(q_o - q, 0))[2]) / np.linalg.norm(d))
    checks.add(
        "obstacle_on_path",
        0 < seg_t < 1 and off < 0.1,
        f"Q_o at {seg_t:.2f} of the segment, {off:.3f} m off it",
    )
    inside = np.asarray(poly.contains(choice.candidates), dtype=bool)
    clear = np.min(np.linalg.norm(choice.candidates[:, None] - obs[None], axis=-1), axis=1)
    feas = inside & (clear >= par.rho_o - 1e-9)
    checks.add(
        "step_3_feasibility",
        np.array_equal(feas, choice.feasible),
        f"feasible = {feas.tolist()} (inside the object and outside every range)",
    )
    best = (
        int(np.flatnonzero(feas)[np.argmin(np.linalg.norm(choice.candidates[feas] - c_o, axis=1))])
        if feas.any()
        else None
    )
    checks.add(
        "step_4_closest_to_centroid",
        best is not None and choice.chosen == best and choice.level == "thesis",
        f"chosen {choice.chosen} ({choice.level})",
    )
    return FigureResult(
        fig,
        checks,
        scenario="fig_3_4.toml",
        metrics={
            "P1": p1,
            "P2": p2,
            "chosen": choice.to_dict(labels),
            "force_here": float(np.linalg.norm(forces.total)),
        },
    )


#: Fig. 3.7's nodes: (id, kind, text, package name behind it).
FLOW_NODES: tuple[tuple[str, str, str, str], ...] = (
    ("faults", "terminal", "Severe faults detected:\ntransport pauses", "events:fault"),
    (
        "formation",
        "process",
        "New optimal formation\nof the healthy robots (Eq. 3.2)",
        "formation:solve_formation",
    ),
    ("assign", "process", "Hungarian reassignment\n(Eq. 3.3-3.4)", "assignment:assign_targets"),
    ("queue", "process", "Queue of healthy robots (Sec. 3.6)", "balance:RepositionQueue"),
    (
        "balance",
        "decision",
        "Next robot in queue:\nbalanced while it moves?\n(Sec. 3.5, Eq. 3.14)",
        "balance:reposition_feasible",
    ),
    ("move", "process", "Move by IAPF (Eq. 3.11)", "iapf:robot_forces"),
    ("localmin", "decision", "Local minimum\ncondition?", "iapf:local_minimum_condition"),
    ("temp", "process", "Temporary target\n(Sec. 3.4, four steps)", "iapf:choose_temporary_target"),
    (
        "reachtemp",
        "decision",
        "Reaching temporary\ntarget condition?",
        "params:MotionParams.temp_tol",
    ),
    ("reachfinal", "decision", "Reaching final\ntarget condition?", "params:MotionParams.goal_tol"),
    ("alldone", "decision", "All robots\nrepositioned?", "balance:RepositionQueue"),
    ("resume", "terminal", "Resume transport (ch. 4)", "transport:transport"),
)


def _package_name(ref: str) -> bool:
    import importlib

    mod, _, attr = ref.partition(":")
    try:
        obj = importlib.import_module(f"mrs_convex.{mod}")
    except ImportError:
        return False
    if mod == "events":
        return attr in obj.EVENT_KINDS
    for part in attr.split("."):
        if part in getattr(obj, "__dataclass_fields__", {}):
            return True
        if not hasattr(obj, part):
            return False
        obj = getattr(obj, part)
    return True


@figure("fig_3_7")
def fig_3_7(ctx: Context) -> FigureResult:
    """Fig. 3.7: flow chart of the one-by-one repositioning, from the package's names."""
    from mrs_convex.events import EVENT_KINDS
    from mrs_convex.params import MotionParams

    mp = MotionParams()
    fig, ax = new_figure(9.0, 11.5)
    ax.set_xlim(-5.6, 6.6)
    ax.set_ylim(-0.6, 15.4)
    ax.axis("off")
    x0, xs = 0.0, 4.45
    ys = {
        "faults": 14.7,
        "formation": 13.55,
        "assign": 12.4,
        "queue": 11.35,
        "balance": 9.85,
        "move": 8.35,
        "localmin": 7.05,
        "reachtemp": 5.35,
        "reachfinal": 3.65,
        "alldone": 1.95,
        "resume": 0.35,
    }
    pos = {k: (x0, y) for k, y in ys.items()}
    pos["temp"] = (xs, 7.05)
    nodes = {nid: (kind, text, ref) for nid, kind, text, ref in FLOW_NODES}
    anchors = {}
    for nid, (kind, text, _ref) in nodes.items():
        w, h = (3.6, 1.3) if kind == "decision" else (3.5, 0.75)
        if nid == "balance":
            w, h = 4.2, 1.7
        anchors[nid] = flow_box(ax, pos[nid], text, width=w, height=h, kind=kind)
    thr = {
        "localmin": f"|F| < force_tol = {mp.force_tol} m/s, away from target\n"
        f"(or stalled {mp.stall_time} s) -> event local_minimum",
        "reachtemp": f"|q - P| < temp_tol = {mp.temp_tol} m -> event escaped",
        "reachfinal": f"|q - q_d| < goal_tol = {mp.goal_tol} m -> event reached",
        "balance": "infeasible -> event deferred",
        "temp": "-> event temporary_target",
    }
    for nid, (kind, _text, ref) in nodes.items():
        x, y = pos[nid]
        note = ref.replace(":", ".") + (f"\n{thr[nid]}" if nid in thr else "")
        if nid == "temp":
            ax.text(
                x,
                y - 0.5,
                note,
                fontsize=6.5,
                ha="center",
                va="top",
                color="#35608a",
                family="monospace",
            )
        else:
            half = 2.1 if nid == "balance" else (1.8 if kind == "decision" else 1.75)
            ax.text(
                x - half - 0.12,
                y + 0.12,
                note,
                fontsize=6.5,
                ha="right",
                va="bottom",
                color="#35608a",
                family="monospace",
            )
    a = anchors
    links = [
        ([a["faults"]["bottom"], a["formation"]["top"]], None),
        ([a["formation"]["bottom"], a["assign"]["top"]], None),
        ([a["assign"]["bottom"], a["queue"]["top"]], None),
        ([a["queue"]["bottom"], a["balance"]["top"]], None),
        ([a["balance"]["bottom"], a["move"]["top"]], "yes"),
        ([a["move"]["bottom"], a["localmin"]["top"]], None),
        ([a["localmin"]["right"], a["temp"]["left"]], "yes"),
        ([a["temp"]["top"], (xs, ys["move"]), a["move"]["right"]], None),
        ([a["localmin"]["bottom"], a["reachtemp"]["top"]], "no"),
        (
            [
                a["reachtemp"]["right"],
                (xs, ys["reachtemp"]),
                (xs, ys["move"] - 0.25),
                (a["move"]["right"][0], ys["move"] - 0.25),
            ],
            "yes: restore final target",
        ),
        ([a["reachtemp"]["bottom"], a["reachfinal"]["top"]], "no"),
        (
            [
                a["reachfinal"]["left"],
                (-5.35, ys["reachfinal"]),
                (-5.35, ys["move"]),
                a["move"]["left"],
            ],
            "no",
            0,
            (-0.3, -0.32),
        ),
        ([a["reachfinal"]["bottom"], a["alldone"]["top"]], "yes"),
        ([a["alldone"]["bottom"], a["resume"]["top"]], "yes"),
        (
            [
                a["alldone"]["right"],
                (5.6, ys["alldone"]),
                (5.6, ys["balance"]),
                a["balance"]["right"],
            ],
            "no: next robot in the queue",
        ),
        (
            [
                a["balance"]["left"],
                (-5.35, ys["balance"]),
                (-5.35, ys["balance"] + 1.05),
                (-0.05, ys["balance"] + 1.05),
            ],
            "no: deferred, robot i+1 tries",
            2,
            (-1.9, 0.05),
        ),
    ]
    for pts, label, *where in links:
        at, off = (where[0], where[1]) if where else (0, (0.08, 0.08))
        flow_link(ax, pts, label=label, label_at=at, label_offset=off)
    ax.set_title(
        "Fig. 3.7 - healthy robots reposition one by one keeping the object balanced\n"
        "(node texts name the package functions and Sec. 3.6 conditions they run)",
        fontsize=10,
    )
    checks = Checks()
    refs_ok = {ref: _package_name(ref) for *_, ref in FLOW_NODES}
    missing = [r for r, ok in refs_ok.items() if not ok]
    checks.add(
        "every_node_names_a_package_function",
        not missing,
        "all resolve" if not missing else f"missing: {missing}",
    )
    kinds = ("local_minimum", "temporary_target", "escaped", "reached", "deferred", "fault")
    checks.add("conditions_are_event_kinds", all(k in EVENT_KINDS for k in kinds), ", ".join(kinds))
    decisions = [nid for nid, (kind, *_r) in nodes.items() if kind == "decision"]
    outs: dict[str, int] = {}
    for pts, *_rest in links:
        for nid in decisions:
            if any(np.allclose(pts[0], a[nid][s]) for s in ("left", "right", "bottom")):
                outs[nid] = outs.get(nid, 0) + 1
    checks.add(
        "every_decision_has_yes_and_no",
        all(outs.get(d, 0) == 2 for d in decisions),
        f"exits per decision: {outs}",
    )
    # the three conditions behave as the chart says
    from mrs_convex.iapf import local_minimum_condition

    trapped = local_minimum_condition([0.01, 0.0], [0.0, 0.0], [1.0, 0.0], mp)
    arriving = local_minimum_condition([0.01, 0.0], [0.0, 0.0], [0.001, 0.0], mp)
    checks.add(
        "local_minimum_condition_behaves",
        trapped and not arriving,
        "|F| ~ 0 far from target: trapped; |F| ~ 0 at target: not trapped",
    )
    return FigureResult(fig, checks, metrics={"motion": mp.as_dict()})
