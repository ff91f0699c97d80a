"""The ``cell`` command's table of sub-commands: one module each, the same bus flags wherever a
command speaks on the bus, and ``--config`` only ever the paper's configuration."""

from __future__ import annotations

import numpy as np
import pytest

from compliant_cell.cli import COMMANDS, build_parser

BUS = ("--cell-id", "--mode", "--connect", "--listen", "--zenoh-config", "--keys", "--user")


def _flags(parser, name: str) -> set[str]:
    sub = next(a for a in parser._actions if a.dest == "command").choices[name]
    return {s for a in sub._actions for s in a.option_strings}


def test_every_command_has_its_module_and_the_same_bus_flags_or_none():
    parser = build_parser()
    names = [m.__name__.rpartition(".")[2] for m in COMMANDS]
    assert len(set(names)) == len(names) == 19
    for name in names:
        flags = _flags(parser, name)
        # all of them, or none (``cell keys`` has a --keys of its own: where to write them)
        assert set(BUS) <= flags or not (set(BUS) - {"--keys"}) & flags, name
    assert set(BUS) <= _flags(parser, "sim") and set(BUS) <= _flags(parser, "run")


@pytest.mark.parametrize("argv, config, zenoh", [
    (["run", "--config", "e", "--angle", "8", "--zenoh-config", "z.json5"], "E", "z.json5"),
    (["sim", "--zenoh-config", "z.json5"], None, "z.json5"),
    (["learner", "--config", "C"], "C", None),
])
def test_config_is_the_paper_configuration_and_zenoh_config_the_file(argv, config, zenoh,
                                                                       monkeypatch):
    monkeypatch.delenv("CELL_ZENOH_CONFIG", raising=False)
    args = build_parser().parse_args(argv)
    assert getattr(args, "config", None) == config and args.zenoh_config == zenoh


def test_config_is_not_the_zenoh_file_anywhere():
    with pytest.raises(SystemExit):
        build_parser().parse_args(["sim", "--config", "z.json5"])


def test_named_gains_and_stiction_reach_the_sweep_and_the_controllers_params(monkeypatch):
    from compliant_cell.cli import sweep as sweep_cli
    from compliant_cell.control.gains import CELL_GAINS, FRANKA_ROS_LARGEST
    from compliant_cell.control.presets import CONFIGS, PAPER_AXES, arm_params
    from compliant_cell.experiments import sweep as sweep_mod
    from compliant_cell.sim_cell.scene import JointFriction

    seen = []

    class Ran(Exception):
        pass

    def fake_run_sweep(cfg, progress=None):
        seen.append(cfg)
        raise Ran

    monkeypatch.setattr(sweep_mod, "run_sweep", fake_run_sweep)
    for argv in (["sweep"], ["sweep", "--gains", "franka_ros_largest", "--joint-stiction", "1"],
                 ["sweep", "--no-joint-friction"]):
        with pytest.raises(Ran):
            sweep_cli.run(build_parser().parse_args(argv))
    default, chosen, off = seen
    assert default.gains == CELL_GAINS and default.scene.friction == JointFriction()
    assert default.scene.friction.enabled and not off.scene.friction.enabled
    assert chosen.gains == FRANKA_ROS_LARGEST and chosen.scene.friction.scale == 1.0
    # the stiff axes of B's master (all but the compliant x and about y) carry 400 N/m, 30 N m/rad
    params = arm_params(CONFIGS["B"], "master", PAPER_AXES, chosen.gains)
    assert max(np.linalg.eigvalsh(np.asarray(params["k_f"]))) == pytest.approx(400.0)
    assert max(np.linalg.eigvalsh(np.asarray(params["k_theta"]))) == pytest.approx(30.0)


@pytest.mark.parametrize("argv", [["--gains", "stiff"], ["--joint-stiction", "-1"],
                                  ["--joint-stiction", "nan"]])
def test_unknown_gains_or_a_bad_stiction_is_refused(argv):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["run", "--config", "E", "--angle", "8", *argv])
