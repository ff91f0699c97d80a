"""The operating point by a stated rule (issue 29, items 3 and 5): Section III-A's cases over a
grid of stiff-axis stiffnesses, pushes and joint frictions, with the rule's quantities.

The rule (docs/fidelity.md, "The operating point by a stated rule"): at each angle, the stiff
axes' yield under the forces the contact applies must stay well below (at most half of) the
travel the analysis says is impossible; then, among the points where it holds, the most of the
paper's orderings. For each point (``K_F/K_THETA/PUSH``: N/m, N m/rad, N), joint friction,
contact model and case at each initial error: one fused episode (seed 0, no sensing noise, the
paper's axes), followed through the controllers' status (every 10 ticks: each arm's ``x* - x``
along tool x and turn about tool y at its CoC, the stiff force and torque it commanded, the
F/T) and the sim's truth (depth, misalignment, net contact force). Per episode it reports the
outcome, the give of each arm's stiff axes and the forces that made it, the yield that helps
the motion the analysis forbids (``yield``) against the travel it needs (``required``, from the
geometry) and their ratio, the ceiling a sliding contact's lateral force puts on that yield
(push / friction over the stiff x axes), the slowest progress over any 5 s and 10 s of pushing
(the jam criterion's quantity), Table II's joint distances, and the trace (every 50 ms) in the
log only. ``--contact`` and ``--referee`` are experiments outside the cell's model: MuJoCo's
friction made slip-free or harder, a jam criterion of one's own, set on the fused cell before
the episode.

Prints one JSON line per episode (without its trace) as it ends and a summary table at the end
(per angle: the outcome, the duration and yield / required). Episodes already in the log
(``--log``, one JSON line each: the same point, friction, contact, criterion, case and angle)
are not run again, so a grid can be run in parts and ``--figure``/``--data``/``--jam-criterion``
redrawn from the log alone (``--no-run``).

    python scripts/operating_point.py --contact soft,noslip \\
        --points 1500/100/15,3000/300/6,3000/300/4,3000/300/3,5000/500/4 \\
        --cases M-rot-wrist,S-rot-wrist,MS-trans --angles 4,6,8,10 \\
        --figure docs/operating_point.svg --data docs/operating_point.json
    python scripts/operating_point.py --points 3000/300/4 --episodes C@4,B@8,D@8,E@8 \\
        --breakaway 1 --stribeck 0.01
    python scripts/operating_point.py --points 3000/300/4 --cases A,B,C,D,E --no-run \\
        --jam-criterion 5/1/0.4
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
from stiff_axes_yield import observed_run  # scripts/ is on the path when run as a script

from compliant_cell.control.gains import CELL_GAINS, Gains
from compliant_cell.control.presets import ANALYSIS_CASES, CONFIGS
from compliant_cell.control.workpieces import (
    HOLE_MOUTH_OFFSET,
    HOLE_RADIUS,
    PEG_RADIUS,
    TOOLTIP_OFFSET,
)
from compliant_cell.protocol import STATUS, TRUTH
from compliant_cell.protocol.messages import ARMS
from compliant_cell.sim_cell.outcome import OutcomeCriteria
from compliant_cell.sim_cell.scene import PVC_FRICTION, JointFriction, SceneOptions

CRITERIA = OutcomeCriteria()
#: The margin of the rule, fixed before the runs: "well below" is at most half.
MARGIN = 0.5
#: Lever of each arm's wrist (flange) to its tooltip (m): the peg's tip, the hole's mouth.
LEVER = {"master": TOOLTIP_OFFSET, "slave": HOLE_MOUTH_OFFSET}
#: The cases with a motion the analysis forbids: which kind of travel, and the arm whose
#: wrist (its CoC) would have to translate (``None``: a rotation of the stiff rotations).
FORBIDDEN = {"M-rot-wrist": "master", "S-rot-wrist": "slave", "MS-trans": None}
#: The workpieces' contact as MuJoCo solves it (``--contact``): the cell's scene as built
#: (``soft``: pyramidal friction cones at impratio 1, MuJoCo's defaults), or, as an experiment
#: outside the cell's model, set on the fused cell's model before the episode: an elliptic cone
#: with friction ten times harder than the normal (``impratio`` 10), or MuJoCo's no-slip
#: post-processing of the friction forces (20 iterations). MuJoCo's XML reference (``option``):
#: its friction is a soft constraint that lets a contact inside its friction cone slip, and
#: these are the two settings it offers against that slip.
CONTACTS = {"soft": {}, "elliptic": {"cone": mujoco.mjtCone.mjCONE_ELLIPTIC, "impratio": 10.0},
            "noslip": {"noslip_iterations": 20}}
TRACE_EVERY_S = 0.05
#: The cell's jam criterion as ``W/MM/DEG`` (``OutcomeCriteria``: window s, depth mm, deg).
REFEREE = (f"{CRITERIA.jam_window_s:g}/{CRITERIA.jam_progress * 1e3:g}/"
           f"{CRITERIA.jam_alignment_deg:g}")
WINDOWS_S = (5.0, 10.0)


# --- the geometry: the travel the analysis says is impossible -------------------------------

def clearance_tilt(depth: float) -> float:
    """The largest tilt (rad) of the peg ``depth`` (m) inside the hole: two-point contact,
    ``D - d cos a = depth sin a`` (Whitney 1982), by bisection."""
    big, small = 2 * HOLE_RADIUS, 2 * PEG_RADIUS
    lo, hi = 1e-9, 0.5
    for _ in range(100):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if big - small * math.cos(mid) - depth * math.sin(mid) > 0 else (lo, mid)
    return lo


def required_travel(case: str, angle_deg: float) -> dict | None:
    """What the stiff axes must give for ``case`` to reach the success depth from
    ``angle_deg``: ``{"value", "unit", "static"}`` (``static``: the paper's Fig. 3d/e picture,
    the wrist's whole offset ``L sin t`` less the radial clearance), or ``None`` for a case the
    analysis lets align through its compliant axes.

    - master compliant in rotation at its wrist: the wrist must come onto the hole's axis. The
      master's line turns with its tool (eq. 2 in the current TCS), so while the tip rides the
      mouth (tilt ``asin(w / L)`` for a wrist ``w`` off the axis) each metre of advance takes
      ``w / L`` off the offset: ``w(s) = L sin t exp(-s / L)``. At the success depth ``s`` the
      peg may still be tilted by the clearance's tilt ``a_s`` about the middle of its engaged
      length, ``(L - s / 2) sin a_s``; the rest is what the stiff axes must give.
    - slave compliant in rotation at its wrist: the master is stiff, its line does not turn; the
      slave's wrist is ``L sin t`` off the peg's axis and may stay ``(L - s / 2) sin a_s`` off.
    - both compliant in translation only: the stiff rotations must turn the pieces by
      ``t - a_s`` between them (deg).
    """
    arm = FORBIDDEN.get(case, "none")
    if arm == "none":
        return None
    t = math.radians(abs(angle_deg))
    s = CRITERIA.success_depth
    a_s = clearance_tilt(s)
    if arm is None:
        return {"value": round(abs(angle_deg) - math.degrees(a_s), 3), "unit": "deg",
                "static": round(abs(angle_deg), 3)}
    lever = LEVER[arm]
    offset = lever * math.sin(t) * (math.exp(-s / lever) if arm == "master" else 1.0)
    value = offset - (lever - s / 2) * math.sin(a_s)
    static = lever * math.sin(t) - (HOLE_RADIUS - PEG_RADIUS)
    return {"value": round(value * 1e3, 3), "unit": "mm", "static": round(static * 1e3, 3)}


def stiff(case: str) -> dict:
    """Per arm, whether its translation along tool x and its rotation about tool y are stiff."""
    c = CONFIGS[case]
    return {arm: {"x": not c.arm(arm).compliant_translation,
                  "ry": not c.arm(arm).compliant_rotation} for arm in ARMS}


def combined_yield(case: str, x_mm: dict, ry_rad: dict) -> float | None:
    """The give of the stiff axes that helps ``case``'s forbidden motion, at one instant: the
    stiff x of both arms plus the other arm's stiff turn times the wrist's lever (mm), or both
    arms' stiff turns (deg); magnitudes, so an upper bound of the helpful give."""
    arm = FORBIDDEN.get(case, "none")
    if arm == "none":
        return None
    s = stiff(case)
    if arm is None:
        return sum(math.degrees(abs(ry_rad[a])) for a in ARMS if s[a]["ry"])
    other = "slave" if arm == "master" else "master"
    give = sum(abs(x_mm[a]) for a in ARMS if s[a]["x"])
    if s[other]["ry"]:
        give += LEVER[arm] * 1e3 * abs(math.sin(ry_rad[other]))
    return give


def ceiling(case: str, gains: Gains) -> float | None:
    """The largest give (mm) a sliding one-point contact can force on the stiff x axes: its
    lateral force is at most push / friction (the normal at right angles to the push, which
    only friction then balances), over each stiff x axis's stiffness; ``None`` where the
    forbidden motion is a rotation (a two-point contact's couple has no such bound)."""
    arm = FORBIDDEN.get(case, "none")
    if arm in ("none", None) or gains.push is None:
        return None
    n_stiff = sum(v["x"] for v in stiff(case).values())
    return round(gains.push / PVC_FRICTION * n_stiff / gains.stiff_k_f * 1e3, 3)


# --- progress: the jam criterion's quantity ----------------------------------------------

def slowest(trace: np.ndarray, window_s: float, force: float = CRITERIA.jam_force) -> dict:
    """Over every ``window_s`` of ``trace`` (rows t s, depth mm, misalignment deg, force N)
    ending with the push on (force above ``force``): the window with the least progress as the
    referee counts it (depth in ``jam_progress`` units or alignment in ``jam_alignment_deg``
    units, the larger), its depth and alignment gained and where it ended; ``None`` figures when
    the episode is shorter than the window."""
    if len(trace) < 2:
        return {"window_s": window_s, "depth_mm": None, "align_deg": None, "at_s": None}
    dt = float(np.median(np.diff(trace[:, 0])))
    n = round(window_s / dt)
    if len(trace) <= n:
        return {"window_s": window_s, "depth_mm": None, "align_deg": None, "at_s": None}
    dd = trace[n:, 1] - trace[:-n, 1]
    da = trace[:-n, 2] - trace[n:, 2]
    pushing = trace[n:, 3] > force
    if not pushing.any():
        return {"window_s": window_s, "depth_mm": None, "align_deg": None, "at_s": None}
    p = np.maximum(dd / (CRITERIA.jam_progress * 1e3), da / CRITERIA.jam_alignment_deg)
    p[~pushing] = np.inf
    i = int(np.argmin(p))
    return {"window_s": window_s, "depth_mm": round(float(dd[i]), 3),
            "align_deg": round(float(da[i]), 3), "at_s": round(float(trace[n + i, 0]), 2)}


def jam_time(trace: np.ndarray, window_s: float, depth_mm: float, align_deg: float,
             force: float = CRITERIA.jam_force) -> float | None:
    """When a jam criterion (less than ``depth_mm`` and ``align_deg`` of progress in
    ``window_s`` while pushing) would have ended the episode of ``trace``; ``None``: never."""
    if len(trace) < 2:
        return None
    n = round(window_s / float(np.median(np.diff(trace[:, 0]))))
    if len(trace) <= n:
        return None
    jam = ((trace[n:, 1] - trace[:-n, 1] < depth_mm) & (trace[:-n, 2] - trace[n:, 2] < align_deg)
           & (trace[n:, 3] > force))
    return round(float(trace[n + int(np.argmax(jam)), 0]), 2) if jam.any() else None


# --- one episode ----------------------------------------------------------------------------

def point_gains(k_f: float, k_theta: float, push: float) -> Gains:
    """The cell's gains with the stiff axes at ``k_f``/``k_theta`` and a lead bound making the
    jammed push ``push`` (N)."""
    return replace(CELL_GAINS, stiff_k_f=k_f, stiff_k_theta=k_theta, max_lead=push / k_f)


def run_episode(case: str, angle: float, gains: Gains, scene: SceneOptions,
                contact: str = "soft", criteria: OutcomeCriteria = CRITERIA) -> dict:
    """One episode with the rule's quantities (the trace under ``trace``); ``contact``: one of
    :data:`CONTACTS`; ``criteria``: the referee's (set on the fused sim before it runs)."""
    series: dict[str, list] = {a: [] for a in ARMS}
    truth: list = []

    def watch(cell) -> None:
        for name, value in CONTACTS[contact].items():
            setattr(cell.sim.cell.model.opt, name, value)
        if criteria != CRITERIA:
            cell.sim.config = replace(cell.sim.config, criteria=criteria)
        node = cell.add_node("operating-point")
        for arm in ARMS:
            def on_status(m, arm=arm) -> None:
                e, w, c = m.pose_error, m.wrench_ext, m.wrench_cmd
                series[arm].append((m.tick, e[0] * 1e3, e[4], w[0], c[0], c[4]))
            node.subscribe(STATUS, on_status, arm=arm)
        node.subscribe(TRUTH, lambda m: truth.append(
            (m.tick, m.depth * 1e3, m.misalignment_deg, m.contact_force)))

    r, most = observed_run(case, angle, gains, scene, watch=watch)
    tr = np.array(truth, dtype=float).reshape(-1, 4)
    if len(tr):
        tr[:, 0] = (tr[:, 0] - tr[0, 0]) * scene.timestep
    s = stiff(case)
    arms = {}
    for arm in ARMS:
        a = np.array(series[arm], dtype=float).reshape(-1, 6)
        arms[arm] = {
            "stiff_x": s[arm]["x"], "stiff_ry": s[arm]["ry"],
            "give_x_mm": round(float(np.abs(a[:, 1]).max(initial=0)), 3),
            "turn_y_deg": round(math.degrees(float(np.abs(a[:, 2]).max(initial=0))), 3),
            "ft_x_n": round(float(np.abs(a[:, 3]).max(initial=0)), 3),
            "ft_lateral_n": round(most[arm]["lateral_n"], 3),
            "stiff_force_x_n": round(float(np.abs(a[:, 4]).max(initial=0)), 3),
            "stiff_torque_y_nm": round(float(np.abs(a[:, 5]).max(initial=0)), 4),
            **getattr(r.metrics, arm).model_dump(),
        }
    # the combined give, instant by instant (the arms' statuses of one tick)
    by_tick = {arm: {row[0]: row for row in series[arm]} for arm in ARMS}
    best, at = None, None
    for tick, m in by_tick["master"].items():
        sl = by_tick["slave"].get(tick)
        if sl is None:
            continue
        y = combined_yield(case, {"master": m[1], "slave": sl[1]},
                           {"master": m[2], "slave": sl[2]})
        if y is not None and (best is None or y > best):
            best, at = y, {"x_mm": [round(m[1], 3), round(sl[1], 3)],
                           "turn_y_deg": [round(math.degrees(m[2]), 3),
                                          round(math.degrees(sl[2]), 3)]}
    need = required_travel(case, angle)
    force_yield = None
    if need is not None:  # the same yield from the forces: F / k, T / k_theta
        if need["unit"] == "deg":
            force_yield = sum(math.degrees(arms[a]["stiff_torque_y_nm"] / gains.stiff_k_theta)
                              for a in ARMS if s[a]["ry"])
        else:
            arm = FORBIDDEN[case]
            other = "slave" if arm == "master" else "master"
            force_yield = sum(arms[a]["ft_x_n"] / gains.stiff_k_f * 1e3 for a in ARMS
                              if s[a]["x"])
            if s[other]["ry"]:
                force_yield += (LEVER[arm] * 1e3 * arms[other]["stiff_torque_y_nm"]
                                / gains.stiff_k_theta)
    rule = None
    if need is not None:
        ratio = best / need["value"] if best is not None else None
        rule = {"required": need["value"], "unit": need["unit"], "static": need["static"],
                "yield": None if best is None else round(best, 3),
                "yield_at": at, "force_yield": None if force_yield is None
                else round(force_yield, 3), "ceiling": ceiling(case, gains),
                "ratio": None if ratio is None else round(ratio, 3),
                "holds": None if ratio is None else ratio <= MARGIN}
    decimate = max(1, round(TRACE_EVERY_S / (10 * scene.timestep)))
    return {
        "case": case, "angle_deg": angle, "prediction": CONFIGS[case].prediction,
        "outcome": r.outcome, "duration_s": round(r.metrics.duration_s, 3),
        "reason": r.reason, "final": r.final.model_dump(),
        "peak_net_contact_force": r.metrics.peak_net_contact_force,
        "arms": arms, "rule": rule,
        "progress": [slowest(tr, w) for w in WINDOWS_S],
        "trace": [[round(float(v), 3) for v in row] for row in tr[::decimate]],
    }


# --- the grid, the log, the summary ---------------------------------------------------------

def parse_points(text: str) -> list[tuple[float, float, float]]:
    out = []
    for item in text.split(","):
        try:
            k_f, k_theta, push = (float(v) for v in item.split("/"))
        except ValueError:
            raise SystemExit(f"--points: {item!r} is not K_F/K_THETA/PUSH") from None
        point_gains(k_f, k_theta, push)  # refused here if out of range
        out.append((k_f, k_theta, push))
    return out


def parse_episodes(a) -> list[tuple[str, float]]:
    if a.episodes:
        out = []
        for item in a.episodes.split(","):
            case, _, angle = item.partition("@")
            if case not in CONFIGS or not angle:
                raise SystemExit(f"--episodes: {item!r} is not CASE@ANGLE (a configuration "
                                 f"of {', '.join(CONFIGS)})")
            out.append((case, float(angle)))
        return out
    cases = a.cases.split(",")
    for c in cases:
        if c not in CONFIGS:
            raise SystemExit(f"--cases: unknown configuration {c!r}")
    signs = {"+": (1,), "-": (-1,), "+-": (1, -1)}[a.signs]
    return [(c, s * float(x)) for c in cases for x in a.angles.split(",") for s in signs]


def friction_label(breakaway: float | None, stribeck: float) -> str:
    return "none" if breakaway is None else f"breakaway {breakaway:g}x / {stribeck:g} rad/s"


def key(rec: dict) -> tuple:
    p = rec["point"]
    return (p["k_f"], p["k_theta"], p["push_n"], rec["friction"], rec.get("contact", "soft"),
            rec.get("referee", REFEREE), rec["case"], rec["angle_deg"])


def load_log(path: Path) -> dict[tuple, dict]:
    if not path.exists():
        return {}
    out = {}
    for line in path.read_text().splitlines():
        if line.strip():
            rec = json.loads(line)
            out[key(rec)] = rec
    return out


def short(rec: dict) -> dict:
    return {k: v for k, v in rec.items() if k != "trace"}


CODE = {"success": "ins", "jam": "jam", "timeout": "t/o", "rotation_failure": "rot",
        "fault": "flt"}


def summary(records: list[dict]) -> str:
    """One row per point, friction and case: per angle the outcome, the duration and, for a
    forbidden motion, yield / required (the rule holds at <= 0.5)."""
    rows: dict[tuple, dict] = {}
    angles = sorted({r["angle_deg"] for r in records}, key=lambda x: (abs(x), -x))
    for r in records:
        p = r["point"]
        fr = r["friction"] + ("" if r.get("contact", "soft") == "soft" else
                              f", contact {r['contact']}") + (
            f", jam {r['referee']}" if "referee" in r else "")
        row = rows.setdefault((f"{p['k_f']:g}/{p['k_theta']:g}/{p['push_n']:g} N", fr,
                               r["case"]), {})
        cell = f"{CODE.get(r['outcome'], r['outcome'])} {r['duration_s']:.1f}s"
        if r["rule"] and r["rule"]["ratio"] is not None:
            cell += f" {r['rule']['ratio']:.2f}"
        row[r["angle_deg"]] = cell
    head = ["point", "friction", "case"] + [f"{a:+g}" for a in angles]
    lines = ["  ".join(head)]
    for (pt, fr, case), row in rows.items():
        lines.append("  ".join([pt, fr, case] + [row.get(a, "-") for a in angles]))
    return "\n".join(lines)


def criterion_table(records: list[dict], text: str) -> str:
    """When the jam criterion ``W/MM/DEG`` would have ended each episode, from its trace:
    one line per episode whose outcome it changes (a success or timeout it calls a jam)."""
    try:
        window, mm, deg = (float(v) for v in text.split("/"))
    except ValueError:
        raise SystemExit(f"--jam-criterion: {text!r} is not W/MM/DEG") from None
    lines = [f"jam criterion: less than {mm:g} mm and {deg:g} deg of progress in {window:g} s "
             f"(a rate of {mm / window:.3g} mm/s, {deg / window:.3g} deg/s), while pushing"]
    changed = 0
    for r in records:
        t = jam_time(np.array(r["trace"], dtype=float).reshape(-1, 4), window, mm, deg)
        if r["outcome"] != "jam" and t is not None:
            p = r["point"]
            changed += 1
            lines.append(f"  {p['k_f']:g}/{p['k_theta']:g}/{p['push_n']:g} N {r['friction']} "
                         f"{r['case']} {r['angle_deg']:+g}: {r['outcome']} in "
                         f"{r['duration_s']:.1f} s -> jam at {t:.1f} s")
    lines.append(f"  {changed} of {len(records)} episodes change")
    return "\n".join(lines)


# --- the figure (hand-written SVG: no plotting library) -------------------------------------

COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#17becf")


ROW_TITLE = {"soft": "the cell's contact (MuJoCo's soft friction, as built)",
             "noslip": "with MuJoCo's no-slip friction (an experiment, not the cell's model)",
             "elliptic": "with elliptic cones, impratio 10 (an experiment, not the cell's model)"}


def figure(records: list[dict], points: list[tuple], contacts: list[str],
           angles: list[float]) -> str:
    """Yield against the required travel, per angle: one column per forbidden motion, one row
    per contact model; the required travel (solid), the rule's bound (half of it, dashed), the
    paper's static picture (dotted); per point (``K_F, K_THETA, PUSH``) its yields (filled:
    inserted, open: jammed or timed out; circles +, triangles -) and the ceiling a sliding
    contact puts on them (thin line of its colour)."""
    cols = [c for c in FORBIDDEN if any(r["case"] == c for r in records)]
    rows = [c for c in contacts if any(r.get("contact", "soft") == c for r in records)]
    w_panel, h_panel, left, top, gap, vgap = 280, 220, 60, 50, 70, 95
    width = left + len(cols) * (w_panel + gap) + 190
    height = top + len(rows) * (h_panel + vgap) - 20
    a_lo, a_hi = min(abs(a) for a in angles) - 1, max(abs(a) for a in angles) + 1
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
           f'viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="11">',
           f'<rect width="{width}" height="{height}" fill="white"/>']
    label = {pt: f"{pt[0]:g} N/m, {pt[1]:g} N m/rad, {pt[2]:g} N" for pt in points}
    colour = {pt: COLOURS[i % len(COLOURS)] for i, pt in enumerate(points)}
    grid_a = np.linspace(a_lo, a_hi, 50)
    for row, contact in enumerate(rows):
        y0 = top + row * (h_panel + vgap)
        out.append(f'<text x="{left}" y="{y0 - 30}" font-size="13" font-weight="bold">'
                   f'{ROW_TITLE.get(contact, contact)}</text>')
        for i, case in enumerate(cols):
            x0 = left + i * (w_panel + gap)
            recs = [r for r in records if r["case"] == case and r["rule"]
                    and r.get("contact", "soft") == contact]
            unit = "deg" if FORBIDDEN[case] is None else "mm"
            need = [required_travel(case, a)["value"] for a in grid_a]
            static = [required_travel(case, a)["static"] for a in grid_a]
            y_hi = max(need + static) * 1.1

            def px(a, x0=x0):
                return x0 + (abs(a) - a_lo) / (a_hi - a_lo) * w_panel

            def py(v, y0=y0, y_hi=y_hi):
                return y0 + h_panel - min(v, y_hi) / y_hi * h_panel

            out.append(f'<rect x="{x0}" y="{y0}" width="{w_panel}" height="{h_panel}" '
                       f'fill="none" stroke="#444"/>')
            out.append(f'<text x="{x0 + w_panel / 2}" y="{y0 - 8}" text-anchor="middle" '
                       f'font-size="12">{case} (the analysis: jams)</text>')
            for a in range(math.ceil(a_lo), math.floor(a_hi) + 1):
                out.append(f'<line x1="{px(a):.1f}" y1="{y0 + h_panel}" x2="{px(a):.1f}" '
                           f'y2="{y0 + h_panel + 4}" stroke="#444"/>'
                           f'<text x="{px(a):.1f}" y="{y0 + h_panel + 16}" '
                           f'text-anchor="middle">{a}</text>')
            step = 10 ** math.floor(math.log10(y_hi / 2))
            step *= 2 if y_hi / step > 8 else 1
            v = 0.0
            while v <= y_hi:
                out.append(f'<line x1="{x0 - 4}" y1="{py(v):.1f}" x2="{x0}" y2="{py(v):.1f}" '
                           f'stroke="#444"/><text x="{x0 - 6}" y="{py(v) + 4:.1f}" '
                           f'text-anchor="end">{v:g}</text>')
                v += step
            out.append(f'<text x="{x0 + w_panel / 2}" y="{y0 + h_panel + 32}" '
                       f'text-anchor="middle">initial error (deg)</text>')
            what = "stiff turns" if unit == "deg" else "stiff axes' give"
            out.append(f'<text transform="translate({x0 - 40},{y0 + h_panel / 2}) '
                       f'rotate(-90)" text-anchor="middle">{what} ({unit})</text>')
            for values, style in ((need, ""),
                                  ([v * MARGIN for v in need], ' stroke-dasharray="6 4"'),
                                  (static, ' stroke-dasharray="2 3"')):
                pts = " ".join(f"{px(a):.1f},{py(v):.1f}"
                               for a, v in zip(grid_a, values, strict=True))
                out.append(f'<polyline points="{pts}" fill="none" stroke="black"{style}/>')
            off = 0
            for pt in points:
                if not any((r["point"]["k_f"], r["point"]["k_theta"], r["point"]["push_n"])
                           == pt for r in recs):
                    continue
                c = ceiling(case, point_gains(*pt))
                if c is not None and c < y_hi:
                    out.append(f'<line x1="{x0}" y1="{py(c):.1f}" x2="{x0 + w_panel}" '
                               f'y2="{py(c):.1f}" stroke="{colour[pt]}" stroke-width="0.8" '
                               f'opacity="0.7"/>')
                elif c is not None:  # off the scale: its value at the top
                    out.append(f'<text x="{x0 + w_panel - 4}" y="{y0 + 12 + 12 * off}" '
                               f'text-anchor="end" fill="{colour[pt]}">ceiling {c:g} mm '
                               f'(above)</text>')
                    off += 1
            for j, pt in enumerate(points):
                for r in recs:
                    p = r["point"]
                    if (p["k_f"], p["k_theta"], p["push_n"]) != pt or r["rule"]["yield"] is None:
                        continue
                    dx = (j - (len(points) - 1) / 2) * 4 + (3 if r["angle_deg"] < 0 else 0)
                    fill = colour[pt] if r["outcome"] == "success" else "white"
                    cx, cy = px(r["angle_deg"]) + dx, py(r["rule"]["yield"])
                    if r["angle_deg"] < 0:  # the minus sign: a triangle
                        out.append(f'<polygon points="{cx:.1f},{cy - 4.5:.1f} {cx - 4:.1f},'
                                   f'{cy + 3:.1f} {cx + 4:.1f},{cy + 3:.1f}" fill="{fill}" '
                                   f'stroke="{colour[pt]}" stroke-width="1.5"/>')
                    else:
                        out.append(f'<circle cx="{cx:.1f}" cy="{cy:.1f}" r="4" fill="{fill}" '
                                   f'stroke="{colour[pt]}" stroke-width="1.5"/>')
    lx = left + len(cols) * (w_panel + gap) - gap + 20
    ly = top + 6
    legend = [("line", "black", "", "required travel"),
              ("line", "black", ' stroke-dasharray="6 4"', "the rule's bound (half)"),
              ("line", "black", ' stroke-dasharray="2 3"', "Fig. 3d/e: L sin t - c")]
    legend += [("dot", colour[pt], "", label[pt]) for pt in points]
    for kind, c, style, text in legend:
        if kind == "line":
            out.append(f'<line x1="{lx}" y1="{ly}" x2="{lx + 22}" y2="{ly}" stroke="{c}"'
                       f'{style}/>')
        else:
            out.append(f'<circle cx="{lx + 11}" cy="{ly}" r="4" fill="{c}" stroke="{c}"/>')
        out.append(f'<text x="{lx + 28}" y="{ly + 4}">{text}</text>')
        ly += 18
    for text in ("filled: inserted", "open: jam or timeout", "circle +, triangle -",
                 "thin line: push / friction", "  over the stiff x axes"):
        out.append(f'<text x="{lx}" y="{ly + 4}" fill="#333">{text}</text>')
        ly += 16
    out.append("</svg>")
    return "\n".join(out) + "\n"


def main() -> None:
    doc = __doc__.split("\n\n")
    p = argparse.ArgumentParser(description="\n\n".join(doc[:-1]),
                                epilog="examples:\n" + doc[-1],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--points", default=f"{CELL_GAINS.stiff_k_f:g}/{CELL_GAINS.stiff_k_theta:g}/"
                   f"{CELL_GAINS.push:g}", help="K_F/K_THETA/PUSH[,...]: stiff-axis stiffness "
                   "(N/m, N m/rad) and the jammed push (N; the lead bound is push / K_F)")
    p.add_argument("--cases", default=",".join(ANALYSIS_CASES))
    p.add_argument("--angles", default="4,6,8,10", help="initial errors (deg)")
    p.add_argument("--signs", choices=("+", "-", "+-"), default="+")
    p.add_argument("--episodes", help="CASE@ANGLE[,...] instead of --cases x --angles "
                   "(any configuration, e.g. C@4,B@8)")
    p.add_argument("--breakaway", type=float, help="joint friction at rest as a multiple of "
                   "the identified static friction (JointFriction.breakaway; default none)")
    p.add_argument("--stribeck", type=float, default=0.01, help="Stribeck velocity, rad/s")
    p.add_argument("--contact", default="soft", help="the workpieces' friction as MuJoCo "
                   f"solves it, one or more of {', '.join(CONTACTS)} (default: soft, the "
                   "cell's)")
    p.add_argument("--jam-criterion", action="append", default=[], metavar="W/MM/DEG",
                   help="also tell, from the traces, when a jam criterion of less than MM of "
                   "depth and DEG of alignment in W s while pushing would have ended each "
                   "episode (repeatable; the cell's is 5/0.5/0.2)")
    p.add_argument("--referee", default=REFEREE, metavar="W/MM/DEG",
                   help=f"run with this jam criterion instead of the cell's ({REFEREE}): less "
                   "than MM of depth and DEG of alignment in W s while pushing")
    p.add_argument("--log", type=Path, default=Path("results/operating_point.jsonl"))
    p.add_argument("--rerun", action="store_true", help="run episodes already in the log")
    p.add_argument("--no-run", action="store_true", help="only the log's episodes")
    p.add_argument("--figure", type=Path, help="write the SVG figure here")
    p.add_argument("--data", type=Path, help="write the figure's data (JSON) here")
    a = p.parse_args()
    points = parse_points(a.points)
    contacts = a.contact.split(",")
    for c in contacts:
        if c not in CONTACTS:
            raise SystemExit(f"--contact: {c!r} is not one of {', '.join(CONTACTS)}")
    episodes = parse_episodes(a)
    friction = JointFriction() if a.breakaway is None else JointFriction(
        breakaway=a.breakaway, stribeck_velocity=a.stribeck)
    scene = SceneOptions(friction=friction)
    fr = friction_label(a.breakaway, a.stribeck)
    try:
        window, mm, deg = (float(v) for v in a.referee.split("/"))
        criteria = replace(CRITERIA, jam_window_s=window, jam_progress=mm / 1e3,
                           jam_alignment_deg=deg)
    except ValueError:
        raise SystemExit(f"--referee: {a.referee!r} is not W/MM/DEG") from None
    log = load_log(a.log)
    a.log.parent.mkdir(parents=True, exist_ok=True)
    records = []
    for (k_f, k_theta, push), contact in ((pt, c) for c in contacts for pt in points):
        gains = point_gains(k_f, k_theta, push)
        for case, angle in episodes:
            k = (k_f, k_theta, push, fr, contact, a.referee, case, angle)
            if k in log and not a.rerun:
                records.append(log[k])
                continue
            if a.no_run:
                continue
            rec = {"point": {"k_f": k_f, "k_theta": k_theta, "push_n": push,
                             "lead_mm": round(push / k_f * 1e3, 3)},
                   "friction": fr, "contact": contact,
                   **({} if a.referee == REFEREE else {"referee": a.referee}),
                   **run_episode(case, angle, gains, scene, contact, criteria)}
            with a.log.open("a") as f:
                f.write(json.dumps(rec) + "\n")
            print(json.dumps(short(rec)), flush=True)
            records.append(rec)
    print(summary(records))
    for text in a.jam_criterion:
        print(criterion_table(records, text))
    if a.data:  # one line per episode (its trace left in the log)
        head = {"rule": {"margin": MARGIN, "success_depth_mm": CRITERIA.success_depth * 1e3,
                         "clearance_tilt_deg": round(math.degrees(clearance_tilt(
                             CRITERIA.success_depth)), 3),
                         "lever_mm": {k: round(v * 1e3, 3) for k, v in LEVER.items()},
                         "contact_friction": PVC_FRICTION, "jam_criterion": REFEREE},
                "required": {c: {f"{x:g}": required_travel(c, x) for x in (4, 6, 8, 10, 12)}
                             for c in FORBIDDEN}}
        lines = [json.dumps(short(r)) for r in records]
        a.data.write_text(json.dumps(head)[:-1] + ', "episodes": [\n' + ",\n".join(lines)
                          + "\n]}\n")
    if a.figure:
        a.figure.write_text(figure(records, points, contacts,
                                   sorted({abs(x) for _, x in episodes})))


if __name__ == "__main__":
    main()
