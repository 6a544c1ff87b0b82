"""The command line: one module per command in gateway/cli/, loaded through the one plugin loader."""

from __future__ import annotations

import re

import pytest

from gateway import cli
from gateway.plugins import load


def subcommands(capsys: pytest.CaptureFixture[str]) -> list[str]:
    """The subcommands argparse offers, as its usage error for an unknown one lists them."""
    with pytest.raises(SystemExit) as exit_info:
        cli.build_parser().parse_args(["no-such-command"])
    assert exit_info.value.code == cli.EXIT_USAGE
    err = capsys.readouterr().err
    listed = re.search(r"choose from (.*)\)", err)
    assert listed, err
    return re.findall(r"'([a-z]+)'", listed.group(1))


def test_every_subcommand_has_a_handler_and_every_handler_a_subcommand(capsys):
    assert sorted(subcommands(capsys)) == sorted(cli.HANDLERS)


@pytest.mark.parametrize("command", sorted(cli.HANDLERS))
def test_each_command_is_cmd_command_of_its_own_module_in_gateway_cli(command):
    assert cli.HANDLERS[command] == f"gateway.cli.{command}:cmd_{command}"
    assert callable(load(cli.HANDLERS[command]))
