"""``cell paper --quick`` (issue 5): every step of the main job with the fewest episodes, over
real processes and sweep workers, and what it leaves in ``results/``: the tables, plots,
recordings and the page that shows them (``report.html``)."""

from __future__ import annotations

import base64
import csv
import json
import os
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import pytest

from compliant_cell.control.gains import CELL_GAINS

from procs import CELL

pytestmark = pytest.mark.integration

RERUN = str(Path(sys.executable).parent / "rerun")
PNG = b"\x89PNG\r\n\x1a\n"


class _Page(HTMLParser):
    """What the checks read of report.html: its tables (by id: rows of cells, each cell its
    text and attributes, each row its attributes), its images' sources and its links."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: dict[str, list[tuple[dict, list[tuple[str, dict]]]]] = {}
        self.images: list[str] = []
        self.links: list[str] = []
        self._table: str | None = None
        self._cell: list | None = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "table":
            self._table = a["id"]
            self.tables[self._table] = []
        elif tag == "tr" and self._table:
            self.tables[self._table].append((a, []))
        elif tag == "td" and self._table:
            self._cell = ["", a]
            self.tables[self._table][-1][1].append(self._cell)
        elif tag == "img":
            self.images.append(a["src"])
        elif tag == "a":
            self.links.append(a["href"])

    def handle_endtag(self, tag):
        if tag == "table":
            self._table = None
        elif tag == "td":
            self._cell = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell[0] += data

    def body(self, table: str) -> list[tuple[dict, list]]:
        """The rows of ``table`` that have cells (not its header)."""
        return [(a, cells) for a, cells in self.tables[table] if cells]


def test_cell_paper_quick_writes_the_tables_plots_learned_parameters_and_report(tmp_path):
    out = tmp_path / "results"
    # the cell's own gains: the flow, not the paper's numbers (those are make run's, at the
    # operating point)
    run = subprocess.run(CELL + ["paper", "--quick", "--gains", "cell", "--out", str(out),
                                 "--jobs", "2"],
                         capture_output=True, text=True, timeout=1500)
    assert run.returncode == 0, run.stderr[-3000:]
    assert f"results in {out}/" in run.stdout and "Table I" in run.stdout
    for name in ("table1.md", "table1.csv", "table2.md", "table2.csv", "friction.md",
                 "learned.json", "demo.arrows", "paper.json", "convergence.png", "metrics.png",
                 "trajectories.png", "robustness.md", "robustness.csv", "analysis.md",
                 "analysis.csv", "report.html", "episodes/E.rrd"):
        assert (out / name).stat().st_size > 0, name
    for png in ("convergence.png", "metrics.png", "trajectories.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    learned = json.loads((out / "learned.json").read_text())
    assert {"direction", "compliant_translation", "compliant_rotation", "bic"} <= set(learned)
    rows = list(csv.reader(open(out / "table1.csv")))
    assert rows[0][0] == "config" and rows[1][0] == "E" and rows[1][-1] == "12"  # paper's
    t2 = list(csv.reader(open(out / "table2.csv")))
    assert [r[0] for r in t2[1:]] == ["B", "B", "D", "D", "E", "E", "F", "F"]
    # no contact-force peak above twice the push in Table II's episodes (all successes here)
    assert t2[0][-1] == "peak F/T (N)" and all(r[2] == "1/1" for r in t2[1:]), t2
    assert all(0 < float(r[-1]) <= 2 * CELL_GAINS.push for r in t2[1:]), t2
    summary = json.loads((out / "paper.json").read_text())
    assert [(f["angle_deg"], f["friction"]) for f in summary["friction"]] == [(4.0, True),
                                                                           (4.0, False)]
    assert summary["demo"]["outcome"] == "success"
    assert summary["settings"] == {"gains": "cell", "stiffness": [1500.0, 100.0],
                                   "push_n": CELL_GAINS.push,
                                   "described": "1500 N/m, 100 N m/rad, push 15 N",
                                   "joint_stiction": "0.1x"}
    assert "settings: --gains cell (1500 N/m, 100 N m/rad, push 15 N)" in run.stdout
    assert "Settings: --gains cell (1500 N/m, 100 N m/rad, push 15 N), joint stiction 0.1x." in (
        out / "table2.md").read_text()
    # the learner's robustness on its pool: one held-back seed, learned, pushed, E run
    assert summary["robustness"]["6"]["rows"] == 1 and "at 6 deg: the paper's" in run.stdout
    # Section III-A's analysis, reduced to two cases at +4 deg, on the same pool
    analysis = summary["analysis"]
    assert [(r["case"], r["prediction"], [c["angle_deg"] for c in r["cells"]])
            for r in analysis["rows"]] == [("M-rot-wrist", "jams", [4.0]),
                                           ("M-rot-tip", "aligns", [4.0])]
    assert analysis["learned_axes"] and "Section III-A's analysis" in run.stdout
    rob = json.loads((out / "robustness.json").read_text())
    assert [(r["seed"], r["angle_deg"]) for r in rob["rows"]] == [(100, 6.0)]
    _check_report(out, summary, tmp_path)


def _check_report(out: Path, summary: dict, tmp: Path) -> None:
    """results/report.html: the tables with paper.json's figures, every image an embedded PNG,
    the recordings there and sound, the links to the docs to files of the repository."""
    page = _Page()
    page.feed((out / "report.html").read_text())
    # Table I: the cell's edges are paper.json's
    (row_attrs, cells), = page.body("table-i-values")
    e = summary["table_i"]["E"]
    assert cells[0][0] == "E" and cells[1][0] == "12"  # the paper's
    assert float(cells[2][1]["data-value"]) == e["positive"]
    assert float(cells[4][1]["data-value"]) == e["largest_deg"]
    assert [c[0][0] for _, c in page.body("table-i-orderings")] == [
        "A < D", "D < B", "B <= E", "C fails at 4"]
    # Table II: every configuration and arm, each figure paper.json's mean
    rows = page.body("table-ii-values")
    assert [(a["data-config"], a["data-arm"]) for a, _ in rows] == [
        (c, arm) for c in ("B", "D", "E", "F") for arm in ("master", "slave")]
    for a, cells in rows:
        row = summary["table_ii"][a["data-config"]]
        values = [float(c[1]["data-value"]) for c in cells if "data-value" in c[1]]
        assert values == [*(row[a["data-arm"]][k][0] for k in (
            "joint_distance", "weighted_joint_distance", "max_joint_distance")),
            row["duration_s"][0]], (a, values)
    assert len(page.body("table-ii-orderings")) == 4
    assert len(page.body("friction-table")) == len(summary["friction"])
    analysis = page.body("analysis-table")
    assert [c[0][0] for _, c in analysis] == [r["case"] for r in summary["analysis"]["rows"]]
    assert len(page.body("robustness-table")) == 1
    # every figure embedded, a PNG; none fetched from anywhere
    assert len(page.images) == 3
    for src in page.images:
        head, _, data = src.partition(",")
        assert head == "data:image/png;base64", head
        assert base64.b64decode(data)[:8] == PNG
    # one recording (quick: E) at the metric angle, named with the command that opens it
    assert list(summary["recordings"]) == ["E"]
    rrd = Path(summary["recordings"]["E"]["path"])
    assert rrd == out / "episodes" / "E.rrd" and rrd.stat().st_size > 0
    (_, cells), = page.body("recordings-table")
    assert cells[2][0] == f"rerun {rrd}"
    verify = subprocess.run([RERUN, "rrd", "verify", str(rrd)], capture_output=True, text=True,
                            env={**os.environ, "HOME": str(tmp)}, timeout=300)
    assert verify.returncode == 0, verify.stderr[-2000:]
    # the links: to the repository's docs, each to a file that is there
    assert page.links and all(not h.startswith(("http:", "https:")) for h in page.links)
    for href in set(page.links):
        assert (out / href).resolve().is_file(), href
