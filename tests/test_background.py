"""BackgroundLoop: the one thread-with-a-stop-flag every driver runs its loop in."""

from __future__ import annotations

import threading

import pytest

from lerobot_umift.background import BackgroundLoop


class CountingLoop:
    """A loop body that counts its passes and signals its first one."""

    def __init__(self) -> None:
        self.passes = 0
        self.first_pass = threading.Event()
        self.loop = BackgroundLoop(self.run, name="test-counting")

    def run(self) -> None:
        while not self.loop.stop_requested.is_set():
            self.passes += 1
            self.first_pass.set()
            self.loop.stop_requested.wait(0.001)


def test_stop_ends_the_loop_and_forgets_the_thread():
    body = CountingLoop()
    body.loop.start()
    assert body.first_pass.wait(5.0)
    assert body.loop.running and body.loop.started
    body.loop.stop()
    assert not body.loop.running and not body.loop.started
    passes = body.passes
    assert passes >= 1
    assert body.passes == passes  # nothing runs after stop() returned


def test_a_stopped_loop_starts_again_with_the_flag_cleared():
    body = CountingLoop()
    body.loop.start()
    assert body.first_pass.wait(5.0)
    body.loop.stop()
    body.first_pass.clear()
    before = body.passes
    body.loop.start()
    assert body.first_pass.wait(5.0)
    assert not body.loop.stop_requested.is_set()
    body.loop.stop()
    assert body.passes > before


def test_starting_a_running_loop_is_refused():
    body = CountingLoop()
    body.loop.start()
    try:
        with pytest.raises(RuntimeError, match="already running: stop"):
            body.loop.start()
    finally:
        body.loop.stop()


def test_stop_before_start_and_twice_is_harmless():
    body = CountingLoop()
    body.loop.stop()
    body.loop.start()
    body.loop.stop()
    body.loop.stop()
    assert not body.loop.running


def test_a_loop_that_stops_itself_does_not_join_itself():
    done = threading.Event()
    holder: dict[str, BackgroundLoop] = {}
    seen_inside: list[bool] = []

    def run() -> None:
        seen_inside.append(holder["loop"].is_current_thread)
        holder["loop"].stop()  # a driver's failure path: stop from inside the thread
        done.set()

    holder["loop"] = BackgroundLoop(run, name="test-self-stop")
    holder["loop"].start()
    assert done.wait(5.0)
    assert holder["loop"].stop_requested.is_set()
    assert not holder["loop"].started
    assert seen_inside == [True]
    assert not holder["loop"].is_current_thread  # asked from the test's thread


def test_a_loop_that_returns_on_its_own_is_started_but_not_running():
    loop = BackgroundLoop(lambda: None, name="test-returns")
    loop.start()
    loop._thread.join(5.0)  # wait for the body to return, without stop()
    assert loop.started and not loop.running


@pytest.mark.parametrize(("name", "timeout", "message"), [("", 2.0, "thread name"), ("x", 0.0, "join_timeout_s")])
def test_bad_settings_are_named(name, timeout, message):
    with pytest.raises(ValueError, match=message):
        BackgroundLoop(lambda: None, name=name, join_timeout_s=timeout)
