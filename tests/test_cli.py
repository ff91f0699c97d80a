"""The ``cell`` command's table of sub-commands: one module each, the same bus flags wherever a
command speaks on the bus, and ``--config`` only ever the paper's configuration."""

from __future__ import annotations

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
