"""Every command's ``--help`` prints and exits 0 (a ``%`` in a help text once broke
``armsmc tune --help``)."""

import pytest

from armsmc.cli import build_parser, main

COMMANDS = sorted(build_parser()._subparsers._group_actions[0].choices)


def test_every_command_is_listed():
    assert {"derive", "codegen", "simulate", "audit", "tune", "campaign", "reproduce",
            "bench"} <= set(COMMANDS)  # fmt: skip


@pytest.mark.parametrize("command", COMMANDS)
def test_help_exits_zero(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    assert "usage: armsmc " + command in capsys.readouterr().out
