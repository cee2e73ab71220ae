"""``umift wsg50`` against the fake gripper."""

from __future__ import annotations

import re
import socket

import pytest

from lerobot_umift.cli import main
from lerobot_umift.hardware.fake_wsg50 import FakeWSG50Server


def test_home_move_and_status_print_the_state(capsys):
    with FakeWSG50Server() as server:
        args = ["--host", server.host, "--port", str(server.port)]
        assert main(["wsg50", "home", *args]) == 0
        assert main(["wsg50", "move", "42", "--speed", "400", "--force", "30", *args]) == 0
        out = capsys.readouterr().out
        assert "width 42.00 mm" in out and "REFERENCED" in out
        assert server.fingers.force_limit_n == 30.0


def test_errors_are_one_line_with_the_fix(capsys):
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    assert main(["wsg50", "status", "--host", "127.0.0.1", "--port", str(port)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: WSG50 at 127.0.0.1:") and "refused" in err and err.count("\n") == 1
    with FakeWSG50Server() as server:
        assert main(["wsg50", "move", "20", "--host", server.host, "--port", str(server.port)]) == 1
        assert "E_NOT_INITIALIZED" in capsys.readouterr().err
    assert main(["wsg50", "move"]) == 2


def test_fake_server_runs_for_a_while(capsys):
    assert main(["wsg50", "fake-server", "--seconds", "0.1"]) == 0
    assert "fake WSG50 listening on 127.0.0.1:" in capsys.readouterr().out


def test_an_unreferenced_gripper_error_names_the_command_that_homes_it():
    from lerobot_umift.hardware import WSG50StatusError
    from lerobot_umift.hardware.wsg50_client import WSG50Client, WSG50Config

    with FakeWSG50Server() as server:
        with WSG50Client(WSG50Config(host=server.host, port=server.port)) as client:
            with pytest.raises(WSG50StatusError, match="E_NOT_INITIALIZED") as info:
                client.move(20.0, 50.0)
        named = re.search(r"`umift (wsg50 home [^`]*)`", str(info.value))
        assert named is not None, str(info.value)
        assert named.group(1) == f"wsg50 home --host {server.host} --port {server.port}"
        assert main(named.group(1).split()) == 0  # the named command is the fix
        assert server.fingers.referenced
