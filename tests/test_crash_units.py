"""Crash tolerance by default: the default estimator, and the units of the crash protocol."""

import os
import signal
import time
from types import SimpleNamespace

import pytest

from agents.agent.robust import KILL_WAIT, RobustSensor
from agents.transport.errors import Aborted
from scenarios import load_scenario


def test_the_default_estimator_is_flow_and_dac_where_flow_cannot_run():
    assert load_scenario("fig4b-ellipse-2d-n3", ['network.graph="cycle"'])["network"]["estimator"] == "flow"
    assert load_scenario("swarm-uav-ugv-ring-3d")["network"]["estimator"] == "flow"
    max_degree = load_scenario("fig4b-ellipse-2d-n3", ['network.graph="cycle"', 'network.weights="max_degree"'])
    assert max_degree["network"]["estimator"] == "dac"
    tracking = load_scenario("paper-tracking", ["network.graph=path"])
    assert tracking["network"]["estimator"] == "dac"                      # the central fusion: dac only
    fused = load_scenario("paper-tracking", ["network.graph=path", "tracking.fusion=consensus"])
    assert fused["network"]["estimator"] == "flow"
    said = load_scenario("fig4b-ellipse-2d-n3", ['network.graph="cycle"', 'network.estimator="dac"'])
    assert said["network"]["estimator"] == "dac"


def _victim(timeout_s, aborted=False):
    """What RobustSensor._await_kill reads of its sensor: the id, ``timeout_s`` and the link's abort flag."""
    return SimpleNamespace(i=4, timeout_s=timeout_s, link=SimpleNamespace(aborted=aborted))


def test_a_sensor_due_for_a_kill_with_no_launcher_to_send_it_kills_itself_after_its_wait(capsys):
    sent = []
    t0 = time.monotonic()
    RobustSensor._await_kill(_victim(0.2), 150, kill=lambda pid, sig: sent.append((pid, sig)))
    waited = time.monotonic() - t0
    assert sent == [(os.getpid(), signal.SIGKILL)]
    assert waited >= KILL_WAIT * 0.2                                   # it waited its whole bound first
    assert KILL_WAIT < 1.0                                             # inside the neighbours' timeout_s
    assert "no SIGKILL came within 0.1 s of step 150" in capsys.readouterr().err


def test_a_sensor_waiting_for_its_kill_ends_on_abort_and_kills_nothing():
    sent = []
    with pytest.raises(Aborted, match="aborted while it waited for its kill at step 150"):
        RobustSensor._await_kill(_victim(60.0, aborted=True), 150, kill=lambda pid, sig: sent.append(sig))
    assert sent == []
