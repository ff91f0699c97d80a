"""``results/report.html``: the one page of ``cell paper`` to open.

The paper's Table I and Table II beside the cell's, with which of the paper's orderings hold
(Table I: A < D, D < B, B <= E, C fails at 4 deg; Table II: E < D < B in duration and in each
joint distance of the master), the joint-friction question, Section III-A's analysis, the
sensitivity study and the learner's robustness when they were run, every plot ``cell paper``
wrote (embedded, each with a caption saying what to see in it), the settings, the Rerun
recordings of one episode per configuration with the command that opens each, and a link to
``docs/fidelity.md`` beside every disagreement with the paper.

The page is self-contained: CSS inline, images as base64 ``data:`` URIs, no script and nothing
fetched from a network, so it opens from a copied folder or a mail attachment alike. It is made
from :func:`~.paper.run_paper`'s summary (the dict ``paper.json`` keeps) and the PNGs in the
output folder only, with :func:`html.escape` on every text it puts in.
"""

from __future__ import annotations

import base64
import html
import math
import os
from pathlib import Path

from ..control.presets import CONFIGS, PAPER_CONFIGS
from .episode import METRIC_KEYS, settings_line
from .study import ORDERINGS

__all__ = ["write_report", "REPORT", "FIDELITY_DOC", "FIGURES", "table_ii_orderings"]

#: The page's file name in the output folder.
REPORT = "report.html"
#: Where each disagreement with the paper is explained (the repository's docs).
FIDELITY_DOC = Path(__file__).resolve().parents[2] / "docs" / "fidelity.md"

#: The Table II figures compared (per arm) and their column titles.
TABLE_II_KEYS = METRIC_KEYS[:3]
_TABLE_II_TITLES = ("joint distance (rad)", "weighted joint distance", "max joint distance (rad)")

#: ``cell paper``'s plots, in the page's order, each with what to see in it.
FIGURES: dict[str, str] = {
    "convergence.png": (
        "Table I as bars: the largest initial orientation error (deg) from which every "
        "repetition succeeded, per configuration, for each sign of the error, beside the "
        "paper's figure. See whether the bars keep the paper's order (A below D below B, E at "
        "least B, C at zero) rather than its exact heights; a bar at 0 fails at the first "
        "angle."),
    "metrics.png": (
        "Table II as bars: per configuration and arm, the joint distances and the movement's "
        "duration at the metric angle, mean and standard deviation over the successes. See "
        "whether E moves less and finishes sooner than D, and D than B, as in the paper; F, "
        "the paper's future work, stands beside E."),
    "trajectories.png": (
        "One episode per configuration at the metric angle (seed 0): insertion depth, "
        "orientation error and contact force over time. A success reaches full depth with the "
        "error near zero; a jam stalls at a depth with the error held and the force at the "
        "push; compare how fast each configuration removes the error."),
}
_STUDY_CAPTION = (
    "The sensitivity study for {name}: each configuration's convergence region (deg; 0: fails "
    "at 4) as this parameter, which the paper does not fix, varies around the base point. See "
    "over which values the lines keep the paper's order.")

_CSS = """
body{font-family:system-ui,sans-serif;max-width:72rem;margin:2rem auto;padding:0 1rem;
color:#222;line-height:1.4}
h1{font-size:1.6rem}h2{font-size:1.25rem;margin-top:2rem;border-bottom:1px solid #ccc}
table{border-collapse:collapse;margin:.6rem 0;font-size:.9rem}
th,td{border:1px solid #bbb;padding:.25rem .5rem;text-align:left;vertical-align:top}
th{background:#f0f0f0}td.num{text-align:right;font-variant-numeric:tabular-nums}
.ok{color:#176b2c;font-weight:600}.no{color:#b3261e;font-weight:600}.na{color:#777}
figure{margin:1rem 0}figure img{max-width:100%;border:1px solid #ddd}
figcaption{font-size:.9rem;color:#444;max-width:60rem}
code{background:#f4f4f4;padding:0 .2rem}
"""


def _e(text: object) -> str:
    return html.escape(str(text))


def _num(v: float | None, fmt: str = "{:g}") -> str:
    return "—" if v is None or (isinstance(v, float) and math.isnan(v)) else fmt.format(v)


def _region(v: float | None) -> str:
    """A convergence region's edge (deg), or ``fails`` when the first angle failed."""
    return "fails" if v is None else f"{v:g}"


def _mark(held: bool | None, why: str = "") -> str:
    """A cell saying whether an ordering holds (``None``: not run); ``why`` follows a no."""
    if held is None:
        return '<td class="na">not run</td>'
    return '<td class="ok">holds ✓</td>' if held else f'<td class="no">does not ✗{why}</td>'


class _Page:
    """The page as it is built: sections of HTML, and the link to the fidelity doc."""

    def __init__(self, out: Path) -> None:
        self.out = out
        self.parts: list[str] = []
        # relative, so the page and the repository can move together
        self.fidelity = os.path.relpath(FIDELITY_DOC, out.resolve())

    def add(self, *parts: str) -> None:
        self.parts.extend(parts)

    def why(self) -> str:
        """The link beside a disagreement."""
        return f' <a class="why" href="{_e(self.fidelity)}">why: docs/fidelity.md</a>'

    def table(self, table_id: str, head: list[str] | str, rows: list[str]) -> None:
        head_html = head if isinstance(head, str) else (
            "<tr>" + "".join(f"<th>{_e(h)}</th>" for h in head) + "</tr>")
        self.add(f'<table id="{_e(table_id)}"><thead>{head_html}</thead><tbody>'
                 + "".join(rows) + "</tbody></table>")


def _table_i_orderings(table_i: dict) -> dict[str, tuple[bool, bool | None]]:
    """Per ordering of the paper's Table I: whether the paper's figures keep it and whether the
    cell's do (``None``: a configuration it needs was not swept)."""
    paper = {c: row["paper_deg"] for c, row in table_i.items() if row["in_paper"]}
    cell = {c: row["largest_deg"] for c, row in table_i.items()}
    out = {}
    for name, holds in ORDERINGS.items():
        try:
            held: bool | None = holds(cell)
        except KeyError:
            held = None
        try:
            in_paper = holds(paper)
        except KeyError:  # the paper's table has every configuration the orderings name
            in_paper = True
        out[name] = (in_paper, held)
    return out


def table_ii_orderings(table_ii: dict, paper: dict) -> dict[str, tuple[bool, bool | None]]:
    """E < D < B on the duration and on each joint distance of the master (the arm B moves):
    per quantity, whether the paper's figures keep it and whether the cell's means do
    (``None``: one of B, D, E not run or without a success)."""
    def means(key: str, source: dict, cell: bool) -> list[float] | None:
        vals = []
        for c in ("E", "D", "B"):
            row = source.get(c)
            if row is None or (cell and not row["n"]):
                return None
            if key == "duration_s":
                vals.append(row["duration_s"][0] if cell else row["duration_s"])
            else:
                i = TABLE_II_KEYS.index(key)
                vals.append(row["master"][key][0] if cell else row["master"][i])
        return vals

    out = {}
    for key in ("duration_s", *TABLE_II_KEYS):
        p, c = means(key, paper, False), means(key, table_ii, True)
        label = "duration" if key == "duration_s" else key.replace("_", " ") + " (master)"
        out[f"E < D < B, {label}"] = (
            p is not None and p[0] < p[1] < p[2], None if c is None else c[0] < c[1] < c[2])
    return out


def _orderings_section(page: _Page, table_id: str,
                       orderings: dict[str, tuple[bool, bool | None]]) -> None:
    rows = []
    for name, (paper, cell) in orderings.items():
        rows.append(f"<tr><td>{_e(name)}</td>{_mark(paper)}{_mark(cell, page.why())}</tr>")
    page.table(table_id, ["ordering", "paper", "cell"], rows)


def _protocol(sweep: object) -> str:
    """The sweep's protocol in a sentence (empty when the summary does not say it)."""
    if not isinstance(sweep, dict) or "reps" not in sweep:
        return ""
    return (f" {sweep['reps']} repetition(s) an angle, {sweep['start_deg']:g} to "
            f"{sweep['stop_deg']:g} deg in {sweep['step_deg']:g} deg steps.")


def _edge(row: dict, key: str) -> str:
    """A Table I cell of the cell's: the region's edge (deg) in ``data-value`` too."""
    if key not in row:
        return '<td class="na">not swept</td>'
    v = row[key]
    value = "" if v is None else f' data-value="{v:g}"'
    return f'<td class="num"{value}>{_region(v)}</td>'


def _configurations(page: _Page, summary: dict) -> None:
    """The paper's configurations A-E and F, its future work, each in a line."""
    page.add("<h2 id='configurations'>The configurations</h2>")
    page.table("configurations-table", ["config", "what is compliant"],
               [f"<tr><td>{_e(name)}</td><td>{_e(CONFIGS[name].description)}</td></tr>"
                for name in PAPER_CONFIGS])


def _table_i(page: _Page, summary: dict) -> None:
    t1 = summary["table_i"]
    page.add("<h2 id='table-i'>Table I: convergence region</h2>",
             "<p>The largest initial orientation error (deg) from which every repetition "
             "succeeded, per sign of the error and both together; “fails” when the first "
             f"angle already failed.{_protocol(summary.get('sweep'))}</p>")
    rows = []
    for c, row in t1.items():
        paper = "—" if not row["in_paper"] else (
            "fails at 4" if row["paper_deg"] is None else f"{row['paper_deg']:g}")
        same = row["in_paper"] and row["largest_deg"] == row["paper_deg"]
        note = ("" if not row["in_paper"] else '<td class="ok">same</td>' if same
                else f'<td class="no">differs{page.why()}</td>')
        edges = "".join(_edge(row, k) for k in ("positive", "negative", "largest_deg"))
        rows.append(f"<tr><td>{_e(c)}</td><td class='num'>{_e(paper)}</td>{edges}"
                    f"{note or '<td>—</td>'}</tr>")
    page.table("table-i-values", ["config", "paper (deg)", "cell, + (deg)", "cell, − (deg)",
                                  "cell, both (deg)", "figure"], rows)
    page.add("<p>The paper's orderings of Table I, held against the cell's “both” column:</p>")
    _orderings_section(page, "table-i-orderings", _table_i_orderings(t1))


def _table_ii(page: _Page, summary: dict) -> None:
    t2, paper = summary["table_ii"], summary.get("paper_table_ii") or {}
    angle = summary.get("metric_angle")
    page.add(f"<h2 id='table-ii'>Table II: motion at {_e(_num(angle))} deg</h2>",
             "<p>Per configuration and arm, the joint distances and the movement's duration, "
             "mean ± standard deviation over the successful repetitions, beside the paper's "
             "figure.</p>")
    head = ("<tr><th rowspan='2'>config</th><th rowspan='2'>arm</th>"
            "<th rowspan='2'>successes</th>"
            + "".join(f"<th colspan='2'>{_e(t)}</th>" for t in (*_TABLE_II_TITLES,
                                                                 "duration (s)"))
            + "<th rowspan='2'>peak F/T (N)</th></tr><tr>"
            + "<th>cell</th><th>paper</th>" * 4 + "</tr>")
    rows = []
    for c, row in t2.items():
        ref = paper.get(c, {})
        for arm in ("master", "slave"):
            cells = [f"<td>{_e(c)}</td><td>{arm}</td><td>{row['n']}/{row['of']}</td>"]
            figures = [(row[arm][k], (ref.get(arm) or (None,) * 3)[i], 2)
                       for i, k in enumerate(TABLE_II_KEYS)]
            figures.append((row["duration_s"], ref.get("duration_s"), 1))
            for (m, sd), p, digits in figures:
                shown = _num(m, f"{{:.{digits}f}}") + (
                    "" if math.isnan(m) else f" ± {sd:.{digits}f}")
                value = "" if math.isnan(m) else f' data-value="{m!r}"'
                cells.append(f'<td class="num"{value}>{_e(shown)}</td>'
                             f'<td class="num">{_e(_num(p))}</td>')
            cells.append(f'<td class="num">{_e(_num(row[arm]["peak_contact_force"], "{:.1f}"))}'
                         "</td>")
            rows.append(f'<tr data-config="{_e(c)}" data-arm="{arm}">{"".join(cells)}</tr>')
    page.table("table-ii-values", head, rows)
    page.add("<p>The paper's ordering of Table II, held against the cell's means:</p>")
    _orderings_section(page, "table-ii-orderings", table_ii_orderings(t2, paper))


def _friction(page: _Page, summary: dict) -> None:
    page.add("<h2 id='friction'>Joint friction and C</h2>",
             f"<p>The paper's C ({_e(CONFIGS['C'].description)}) fails at 4 deg. The cell's "
             "C with the joint friction on and off: whether the joints' friction decides "
             "it.</p>")
    rows = []
    for f in summary["friction"]:
        agrees = f["outcome"] != "success"
        rows.append(f"<tr><td class='num'>{f['angle_deg']:g}</td>"
                    f"<td>{'on' if f['friction'] else 'off'}</td><td>{_e(f['outcome'])}</td>"
                    f"<td>{_e(f['reason'])}</td>"
                    + ("<td class='ok'>fails, as the paper's</td>" if agrees else
                       f"<td class='no'>succeeds{page.why()}</td>") + "</tr>")
    page.table("friction-table", ["C at (deg)", "joint friction", "outcome", "reason",
                            "against the paper"], rows)


def _analysis(page: _Page, summary: dict) -> None:
    a = summary.get("analysis")
    if not a:
        return
    axes = "the learned axes" if a["learned_axes"] else "the paper's axes"
    page.add("<h2 id='analysis'>Section III-A's analysis against the cell</h2>",
             f"<p>Each case's outcome at each initial error (deg), one repetition (seed "
             f"{a['seed']}, sensing noise), {axes}: ✓ agrees with the paper's prediction "
             f"(aligns: success; jams: any other outcome), ✗ does not. "
             f"<b>{a['agree']} of {a['episodes']} agree.</b></p>")
    head = ["case", "source", "prediction", *(f"{e:+g}°" for e in a["errors_deg"])]
    rows, wrong = [], []
    for row in a["rows"]:
        cells = []
        for c in row["cells"]:
            cls = "ok" if c["agrees"] else "no"
            cells.append(f"<td class='{cls}' title='{_e(c['reason'])}'>{_e(c['outcome'])} "
                         f"{'✓' if c['agrees'] else '✗'}</td>")
            if not c["agrees"]:
                wrong.append(f"<li>{_e(row['case'])} at {c['angle_deg']:+g}° (predicted "
                             f"{_e(row['prediction'])}): {_e(c['outcome'])} after "
                             f"{c['duration_s']:.1f} s: {_e(c['reason'])}{page.why()}</li>")
        rows.append(f"<tr><td>{_e(row['case'])}</td><td>{_e(row['source'] or '—')}</td>"
                    f"<td>{_e(row['prediction'])}</td>{''.join(cells)}</tr>")
    page.table("analysis-table", head, rows)
    page.add("<p>Disagreements, with the outcome's reason:</p>",
             "<ul>" + ("".join(wrong) or "<li>none</li>") + "</ul>")


def _study(page: _Page, summary: dict) -> None:
    study = summary.get("study")
    if not study:
        return
    configs = sorted(study[0]["regions"])
    names = list(study[0]["orderings"])
    page.add("<h2 id='study'>Sensitivity study</h2>",
             "<p>Each configuration's convergence region (deg) with one parameter the paper "
             "does not fix varied at a time, and which of Table I's orderings hold there.</p>")
    rows = []
    for p in study:
        regions = "".join(f"<td class='num'>{_e(_region(p['regions'][c]))}</td>"
                          for c in configs)
        held = "".join(_mark(p["orderings"][k]) for k in names)
        rows.append(f"<tr><td>{_e(p['parameter'])}</td><td>{_e(p['value'])}</td>{regions}"
                    f"{held}</tr>")
    page.table("study-table", ["parameter", "value", *configs, *names], rows)


def _robustness(page: _Page, summary: dict) -> None:
    rob = summary.get("robustness")
    if not rob:
        return
    page.add("<h2 id='robustness'>The learner on held-back seeds</h2>",
             "<p>Per demonstration angle: of the held-back teachers, how many demonstrations "
             "gave the paper's parameters, how many results the learner would push, and with "
             "how many of those E succeeded (details in <code>robustness.md</code>).</p>")
    rows = [f"<tr><td class='num'>{_e(a)}</td><td class='num'>{r['meets_paper']}/{r['rows']}"
            f"</td><td class='num'>{r['pushed']}</td><td class='num'>{r['e_success']}</td></tr>"
            for a, r in rob.items()]
    page.table("robustness-table", ["demonstration at (deg)", "paper's result", "pushed",
                              "E succeeded"], rows)


def _figures(page: _Page, summary: dict) -> None:
    figures = dict(FIGURES)
    for name in dict.fromkeys(p["parameter"] for p in summary.get("study") or ()):
        figures[f"study_{name}.png"] = _STUDY_CAPTION.format(name=name)
    page.add("<h2 id='figures'>Figures</h2>")
    for name, caption in figures.items():
        path = page.out / name
        if not path.exists():
            continue
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        page.add(f"<figure><img alt='{_e(name)}' src='data:image/png;base64,{data}'>"
                 f"<figcaption><b>{_e(name)}</b>: {_e(caption)}</figcaption></figure>")


def _recordings(page: _Page, summary: dict) -> None:
    recordings = summary.get("recordings") or {}
    if not recordings:
        return
    page.add("<h2 id='recordings'>Recordings</h2>",
             f"<p>One episode per configuration at {_e(_num(summary.get('metric_angle')))} deg "
             "(seed 0, fused), recorded by the dashboard: the arms, peg and hole in 3-D, each "
             "arm's joints, torques, wrench and pose error over time, the episode's events and "
             "parameters. Open one in the Rerun viewer with the command beside it.</p>")
    rows = [f"<tr><td>{_e(c)}</td><td>{_e(r['outcome'])}</td>"
            f"<td><code>rerun {_e(r['path'])}</code></td></tr>"
            for c, r in recordings.items()]
    page.table("recordings-table", ["config", "outcome", "open with"], rows)


def _rounded(v: object) -> object:
    """Numbers, and lists of them, to 3 decimals (the learned axes)."""
    if isinstance(v, float):
        return round(v, 3)
    if isinstance(v, list):
        return [_rounded(x) for x in v]
    return v


def _settings(page: _Page, summary: dict) -> None:
    s = summary["settings"]
    page.add("<h2 id='settings'>Settings</h2>",
             f"<p>What the paper does not fix, as run: <code>{_e(settings_line(s))}</code>.</p>")
    rows = [f"<tr><td>{_e(k)}</td><td>{_e(v)}</td></tr>" for k, v in s.items()]
    learned = summary.get("learned") or {}
    rows += [f"<tr><td>learned {_e(k.replace('_', ' '))}</td><td>{_e(_rounded(v))}</td></tr>"
             for k, v in learned.items()]
    page.table("settings-table", ["setting", "value"], rows)


def write_report(summary: dict, out: Path | str) -> Path:
    """Write ``report.html`` into ``out`` from ``cell paper``'s ``summary`` (the dict
    ``paper.json`` keeps; its plots read from ``out``); return its path."""
    out = Path(out)
    page = _Page(out)
    wall = summary.get("wall_s")
    page.add("<h1>compliant-cell against the paper</h1>",
             "<p>“Improving dual-arm assembly by master-slave compliance” (ICRA 2019), "
             "reproduced by <code>cell paper</code>"
             + (f" in {wall:.0f} s" if isinstance(wall, (int, float)) else "")
             + f"; {_e(settings_line(summary['settings']))}. Where the cell differs from the "
               f"paper, the link beside it goes to <a href='{_e(page.fidelity)}'>"
               "docs/fidelity.md</a>, which says why.</p>")
    for section in (_configurations, _table_i, _table_ii, _friction, _analysis, _study,
                    _robustness, _figures, _recordings, _settings):
        section(page, summary)
    path = out / REPORT
    path.write_text("<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
                    "<title>compliant-cell: cell paper</title>"
                    f"<style>{_CSS}</style></head><body>\n" + "\n".join(page.parts)
                    + "\n</body></html>\n", encoding="utf-8")
    return path
