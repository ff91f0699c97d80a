"""Configurations as data: the one table (A-F, the Section III-A analysis cases with the
paper's predictions, a file's and the arm flags' configurations of one's own), its refusals,
one's own configuration running as the built-in it equals (in this process and on a Dask
worker), and the analysis table's agreement column."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from compliant_cell.cli import build_parser, main
from compliant_cell.cli.common import configurations_from_args
from compliant_cell.control.presets import (
    ANALYSIS_CASES,
    CONFIGS,
    PAPER_CONFIGS,
    ArmSetup,
    arm_params,
    load_configurations,
)

from procs import CELL
from test_cli import _one_line_error

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "configurations.toml"

#: Section III-A's cases as the paper states them: the arm (or arms) compliant, in what, about
#: which CoC, where the paper says it, and its prediction.
PAPER_ANALYSIS = {
    "M-rot-wrist": ("Fig. 3d", "jams"), "M-rot-tip": ("Fig. 3b", "aligns"),
    "S-rot-tip": ("Fig. 3c", "aligns"), "S-rot-wrist": ("Fig. 3e", "jams"),
    "MS-rot-wrist": ("Sec. III-A-2", "aligns"), "MS-trans": ("Sec. III-A-2", "jams"),
}
STIFF = ArmSetup()  # stiff on every axis at the tooltip, still


def test_the_table_holds_the_paper_and_the_analysis_cases_with_their_predictions():
    assert PAPER_CONFIGS == ("A", "B", "C", "D", "E", "F")
    assert ANALYSIS_CASES == tuple(PAPER_ANALYSIS)
    assert list(CONFIGS) == [*PAPER_CONFIGS, *ANALYSIS_CASES]
    for name in "ABCDE":
        assert CONFIGS[name].source == "Table I" and CONFIGS[name].prediction is None
    for name, (source, prediction) in PAPER_ANALYSIS.items():
        c = CONFIGS[name]
        assert (c.source, c.prediction) == (source, prediction), name
        assert c.master.moves and not c.slave.moves, name  # the master moves in every case
    rot = {"compliant_translation": False, "compliant_rotation": True}
    assert CONFIGS["M-rot-wrist"].master == ArmSetup("wrist", moves=True, **rot)
    assert CONFIGS["M-rot-tip"].master == ArmSetup("tooltip", moves=True, **rot)
    for name in ("M-rot-wrist", "M-rot-tip"):
        assert CONFIGS[name].slave == STIFF
    for name, coc in (("S-rot-tip", "tooltip"), ("S-rot-wrist", "wrist")):
        assert CONFIGS[name].master == ArmSetup(moves=True)  # stiff and moving
        assert CONFIGS[name].slave == ArmSetup(coc, **rot)
    both = CONFIGS["MS-rot-wrist"]
    assert both.master == ArmSetup("wrist", moves=True, **rot) and both.slave == ArmSetup(
        "wrist", **rot)
    trans = CONFIGS["MS-trans"]
    assert trans.master == ArmSetup("tooltip", True, False, moves=True)
    assert trans.slave == ArmSetup("tooltip", True, False)
    # rotation only about y: k_f stiff on every axis, k_theta without y; the stiff slave all 1500
    p = arm_params(CONFIGS["M-rot-wrist"], "master")
    assert p["coc"] == "wrist" and np.allclose(p["k_f"], np.eye(3) * 1500.0)
    assert np.allclose(p["k_theta"], np.diag([100.0, 0.0, 100.0]))
    assert np.allclose(arm_params(CONFIGS["M-rot-wrist"], "slave")["k_theta"], np.eye(3) * 100.0)


def test_the_sweep_and_the_papers_table_i_stay_a_to_e():
    from compliant_cell.experiments.paper import PaperConfig
    from compliant_cell.experiments.sweep import PAPER_TABLE_I, SweepConfig

    assert SweepConfig().configs == ("A", "B", "C", "D", "E")
    assert PaperConfig().sweep.configs == PAPER_CONFIGS
    assert PAPER_TABLE_I == {"A": 4, "B": 12, "C": None, "D": 8, "E": 12}


def test_the_example_file_and_yaml_give_the_built_in_they_write_out(tmp_path):
    example = load_configurations(str(EXAMPLE))
    assert set(example) == {"E-written", "E-tilted-slave", "M-rot-tip-S-rot-wrist",
                            "slave-pushes"}
    e = CONFIGS["E"]
    assert (example["E-written"].master, example["E-written"].slave) == (e.master, e.slave)
    tilted = example["E-tilted-slave"].slave.compliant_translation
    assert np.isclose(np.linalg.norm(tilted[0]), 1.0) and tilted[0][1] < 0  # made a unit vector
    assert example["M-rot-tip-S-rot-wrist"].prediction == "aligns"
    pushes = example["slave-pushes"]
    assert pushes.slave.moves and not pushes.master.moves
    # YAML, F written out: the master publishes its tooltip for the slave's CoC
    yml = tmp_path / "mine.yaml"
    yml.write_text("F-written:\n  master: {translation: task, rotation: task}\n"
                   "  slave: {coc: other_tooltip, translation: task, rotation: task}\n")
    f = load_configurations(str(yml))["F-written"]
    assert (f.master, f.slave) == (CONFIGS["F"].master, CONFIGS["F"].slave)


def test_the_arm_flags_give_the_built_in_they_spell():
    args = build_parser().parse_args(
        ["run", "--angle", "8", "--master-translation", "task", "--master-rotation", "task",
         "--slave-translation", "task", "--slave-rotation", "0,2,0", "--name", "E-flags"])
    custom, own = configurations_from_args(args)
    assert custom == (own,) and own.name == "E-flags"
    assert own.master == CONFIGS["E"].master
    assert own.slave == ArmSetup("tooltip", True, ((0.0, 1.0, 0.0),))  # explicit, made unit
    assert arm_params(own, "slave") == arm_params(CONFIGS["E"], "slave")  # the paper's y, so E's
    flags = build_parser().parse_args(["run", "--angle", "8", "--moves", "slave"])
    assert configurations_from_args(flags)[1].slave.moves
    assert configurations_from_args(build_parser().parse_args(["run", "--angle", "8"])) == (
        (), None)


def _toml(tmp_path: Path, text: str) -> str:
    path = tmp_path / "mine.toml"
    path.write_text(text)
    return str(path)


E_MASTER = '[mine.master]\ntranslation = "task"\nrotation = "task"\n'

#: Bad input, each with a phrase its one line must say: (file text or None, argv after the
#: command's own, phrase). ``{file}``: the file written from the text.
BAD = [
    ('[mine.master]\ncoc = "elbow"\n', ["--config", "mine"], "unknown CoC 'elbow'"),
    (None, ["--master-coc", "elbow"], "invalid choice: 'elbow'"),
    ('[mine.master]\nrotation = [0, 0, 0]\n', ["--config", "mine"], "is zero"),
    (None, ["--slave-rotation", "0,0,0"], "is zero"),
    ('[mine.master]\nrotation = [nan, 0, 1]\n', ["--config", "mine"], "not finite"),
    (None, ["--master-rotation", "inf,0,1"], "must be a finite number"),
    ('[mine.master]\nrotation = [0, 1]\n', ["--config", "mine"],
     "an axis is three numbers [x, y, z], got 2"),
    (None, ["--master-translation", "1,0"], "an axis is three numbers [x, y, z], got 2"),
    ('[mine.master]\nrotation = [[0, 1, 0], [0, 1, 1]]\n', ["--config", "mine"],
     "not orthogonal"),
    ('[mine.master]\nmoves = false\n', ["--config", "mine"], "no arm moves"),
    ('[mine.master]\ncocc = "wrist"\n', ["--config", "mine"],
     "mine.master: unknown key 'cocc' (known: coc, translation, rotation, moves)"),
    ('[mine]\nspeed = 0.02\n' + E_MASTER, ["--config", "mine"], "mine: unknown key 'speed'"),
    ('[mine.master]\nrotation = "yes"\n', ["--config", "mine"],
     "mine.master.rotation: 'none', 'task' or a list of axes"),
    ('[mine]\nprediction = "maybe"\n' + E_MASTER, ["--config", "mine"],
     "prediction 'maybe' is not one of aligns, jams"),
    ('[e.master]\nrotation = "task"\n', ["--config", "e"],
     "the name of a built-in configuration (E) already"),
    ('[m-rot-WRIST.master]\nrotation = "task"\n', ["--config", "E"], "built-in"),
    ('[mine.master\n', ["--config", "mine"], "is not TOML"),
    (None, ["--config", "nope"], "unknown configuration 'nope': one of A, B, C"),
    (None, ["--name", "B", "--master-rotation", "task"], "the name of a built-in"),
    (None, ["--config", "E", "--master-rotation", "task"], "one or the other"),
    (None, [], "say what to run"),
]


@pytest.mark.parametrize("text, argv, said", BAD)
def test_bad_input_is_refused_with_one_line(text, argv, said, tmp_path, capsys):
    argv = ["run", "--angle", "8", "--fused", *(
        ["--configs-file", _toml(tmp_path, text)] if text is not None else []), *argv]
    assert _code(argv) == 2
    err = capsys.readouterr().err
    assert said in _one_line_error(err, "run"), err
    # an argparse error has its usage above the line; a refusal of run's own is the line alone
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1 or lines[0].startswith("usage:"), err


def _code(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exit_:
        return exit_.code


@pytest.mark.parametrize("argv, said", [
    (["sweep", "--configs", "E,nope"], "unknown configuration 'nope'"),
    (["study", "--configs", "A,B,C,D,E,nope"], "unknown configuration 'nope'"),
    (["analysis", "--cases", "nope"], "unknown configuration 'nope'"),
    (["analysis", "--cases", "E"], "have no prediction"),
    (["analysis", "--angles", "-4"], "sizes of the error, > 0"),
    (["sweep", "--configs-file", "{tmp}/mine.json"], "is .toml, .yaml or .yml"),
    (["study", "--configs-file", "{tmp}/none.yaml"], "cannot read"),
    (["analysis", "--moves", "none"], "invalid choice: 'none'"),
])
def test_the_experiment_commands_refuse_the_same_way(argv, said, tmp_path, capsys):
    (tmp_path / "mine.json").write_text("{}")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert _code(argv) == 2
    assert said in _one_line_error(capsys.readouterr().err, argv[0])


def test_the_experiment_commands_take_a_files_and_the_flags_configurations(monkeypatch):
    """What ``cell sweep``, ``cell study`` and ``cell analysis`` hand their experiment: the
    names in the table's spelling, and the configurations of one's own with them."""
    from compliant_cell.cli import analysis as analysis_cli
    from compliant_cell.cli import study as study_cli
    from compliant_cell.cli import sweep as sweep_cli
    from compliant_cell.experiments import analysis as analysis_mod
    from compliant_cell.experiments import study as study_mod
    from compliant_cell.experiments import sweep as sweep_mod

    seen = []

    class Ran(Exception):
        pass

    def fake(cfg, *a, **kw):
        seen.append(cfg)
        raise Ran

    for mod, name in ((sweep_mod, "run_sweep"), (study_mod, "run_study"),
                      (analysis_mod, "run_analysis")):
        monkeypatch.setattr(mod, name, fake)
    file = ["--configs-file", str(EXAMPLE)]
    for cli, argv in ((sweep_cli, ["sweep", *file, "--configs", "e,e-TILTED-slave"]),
                      (sweep_cli, ["sweep", "--master-coc", "wrist", "--master-rotation",
                                   "task"]),
                      (study_cli, ["study", *file, "--configs", "a,b,c,d,e,slave-pushes"]),
                      (analysis_cli, ["analysis", *file, "--cases",
                                      "m-rot-tip,M-rot-tip-S-rot-wrist"]),
                      (analysis_cli, ["analysis"])):
        with pytest.raises(Ran):
            cli.run(build_parser().parse_args(argv))
    sweep, flags, study, analysis, default = seen
    example = load_configurations(str(EXAMPLE))
    assert sweep.configs == ("E", "E-tilted-slave") and set(sweep.custom) == set(
        example.values())
    assert flags.configs == ("custom",) and flags.custom[0].master == ArmSetup(
        "wrist", False, True, moves=True)
    assert study.configs == ("A", "B", "C", "D", "E", "slave-pushes")
    assert analysis.cases == ("M-rot-tip", "M-rot-tip-S-rot-wrist")
    assert default.cases == ANALYSIS_CASES and default.angles == (4, 6, 8, 10, 12)
    assert default.signs == (1, -1) and default.seed == 0


def test_the_agreement_column_is_the_outcome_against_the_prediction():
    """Scripted outcomes for two cases (one predicted to align, one to jam) at two errors:
    each cell agrees exactly when success meets aligns or another outcome meets jams."""
    from test_sweep import _result

    from compliant_cell.experiments.analysis import AnalysisConfig, analysis_jobs, analysis_result

    cfg = AnalysisConfig(cases=("M-rot-tip", "M-rot-wrist"), angles=(4.0,), signs=(1, -1))
    outcomes = {("M-rot-tip", 4.0): "success", ("M-rot-tip", -4.0): "jam",
                ("M-rot-wrist", 4.0): "success", ("M-rot-wrist", -4.0): "rotation_failure"}
    jobs = analysis_jobs(cfg)
    assert [(j.request.config, j.request.angle_deg) for j in jobs] == list(outcomes)
    assert all(j.request.configuration == CONFIGS[j.request.config] for j in jobs)
    assert all(j.request.sensing_noise and j.request.seed == 0 for j in jobs)
    done = [(j, _result(j.request, outcomes[(j.request.config, j.request.angle_deg)]))
            for j in jobs]
    table = analysis_result(cfg, reversed(done), 1.0)  # in any order they finish
    got = {(row.case, c.angle_deg): (c.outcome, c.agrees) for row in table.rows for c in row.cells}
    assert got == {("M-rot-tip", 4.0): ("success", True), ("M-rot-tip", -4.0): ("jam", False),
                   ("M-rot-wrist", 4.0): ("success", False),
                   ("M-rot-wrist", -4.0): ("rotation_failure", True)}
    assert (table.agree, table.episodes) == (2, 4)
    assert [(r.case, c.angle_deg) for r, c in table.disagreements()] == [
        ("M-rot-tip", -4.0), ("M-rot-wrist", 4.0)]


@pytest.mark.integration
def test_a_file_entry_and_the_arm_flags_run_as_the_built_in_they_equal(capsys):
    """``cell run --fused --json`` of E, of the example file's E written out and of the arm
    flags spelling E: the same episode, bit for bit (but for the name)."""
    def run(*argv: str) -> dict:
        assert main(["run", "--angle", "4", "--fused", "--json", *argv]) == 0
        return json.loads(capsys.readouterr().out)

    e = run("--config", "E")
    written = run("--configs-file", str(EXAMPLE), "--config", "e-written")
    flags = run("--master-translation", "task", "--master-rotation", "task",
                "--slave-translation", "task", "--slave-rotation", "task", "--name", "E-flags")
    assert e["outcome"] == "success" and e["metrics"]["duration_s"] > 0
    assert (e.pop("config"), written.pop("config"), flags.pop("config")) == (
        "E", "E-written", "E-flags")
    assert written == e and flags == e


@pytest.mark.integration
def test_a_configuration_of_ones_own_reaches_a_dask_worker(tmp_path):
    """A sweep of the example file's E with a tilted slave axis on one Dask worker (a process
    that knows only the built-in table): its episode is the one this process runs from the
    same request, bit for bit; then the analysis of a reduced set on one worker, the example
    file's case among them."""
    from compliant_cell.experiments.episode import EpisodeRequest, run_request

    out = subprocess.run(CELL + ["sweep", "--configs-file", str(EXAMPLE), "--configs",
                                 "E-tilted-slave", "--reps", "1", "--from", "4", "--to", "4",
                                 "--signs", "+", "--workers", "1", "--json"],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    (episode,) = json.loads(out.stdout)["episodes"]
    tilted = load_configurations(str(EXAMPLE))["E-tilted-slave"]
    here = run_request(EpisodeRequest("E-tilted-slave", 4.0, 0, sensing_noise=True,
                                      configuration=tilted), fused=True)
    assert episode["worker"] != "local" and episode["config"] == "E-tilted-slave"
    assert (episode["outcome"], episode["metrics"]) == (here.outcome,
                                                        here.metrics.model_dump(mode="json"))
    e = run_request(EpisodeRequest("E", 4.0, 0, sensing_noise=True), fused=True)
    assert e.metrics != here.metrics  # the tilt is run, not E

    run = subprocess.run(CELL + ["analysis", "--configs-file", str(EXAMPLE), "--cases",
                                 "M-rot-tip,M-rot-tip-S-rot-wrist", "--angles", "4", "--signs",
                                 "+", "--workers", "1", "--out", str(tmp_path), "--json"],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    table = json.loads(run.stdout)
    assert [(r["case"], r["prediction"]) for r in table["rows"]] == [
        ("M-rot-tip", "aligns"), ("M-rot-tip-S-rot-wrist", "aligns")]
    for row in table["rows"]:
        (cell,) = row["cells"]
        assert cell["angle_deg"] == 4.0 and cell["reason"]
        assert cell["agrees"] == (cell["outcome"] == "success"), cell
    assert table["agree"] == sum(r["cells"][0]["agrees"] for r in table["rows"])
    md = (tmp_path / "analysis.md").read_text()
    assert "| M-rot-tip | Fig. 3b | aligns |" in md and "Disagreements" in md
    rows = (tmp_path / "analysis.csv").read_text().splitlines()
    assert rows[0] == "case,source,prediction,angle_deg,outcome,agrees,duration_s,reason"
    assert len(rows) == 3
