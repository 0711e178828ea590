"""A robot's address as the CLIs take it: host, or host:port (shared/clikit.py)."""

from __future__ import annotations

import click
import pytest
from click.testing import CliRunner

from amoebot.cli import cli
from amoebot.shared import protocol as proto
from amoebot.shared.clikit import robot_address


def test_host_and_port():
    assert robot_address("192.168.4.1") == ("192.168.4.1", proto.UDP_PORT)
    assert robot_address("127.0.0.1:5000") == ("127.0.0.1", 5000)


@pytest.mark.parametrize("text", ["1.2.3.4:x", "1.2.3.4:0", "1.2.3.4:70000", ":5000"])
def test_bad_addresses_are_usage_errors(text):
    with pytest.raises(click.BadParameter):
        robot_address(text)


@pytest.mark.parametrize("args", [["pilot", "--robot", "1.2.3.4:x", "--headless"],
                                  ["mission", "figure-eight", "--robot", "1.2.3.4:x",
                                   "--pose-udp", "47999"]])
def test_cli_names_the_bad_port(args):
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 2 and "the port must be a number" in r.output, r.output
