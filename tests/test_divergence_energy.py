"""Divergence judged by the run's own energy and the start's box, the same on every engine.

The law is a gradient descent on ``V = k_I V_I + k_E V_E``: a run whose V rises above
``ENERGY_FACTOR x (V(0) + bound)`` or whose sensors leave ``BOX_FACTOR x`` the start's
spread has diverged, however finite its numbers (issue 23, part 1). The expected step is
found here from the law's own measures of an uncut run, not from the detector.
"""

import numpy as np
import pytest

from agents.cli import main
from agents.engines.reference import run_distributed_reference, run_reference
from agents.engines.vectorized import run_vectorized
from consensus.problem.bounds import lower_bound
from consensus.problem.divergence import BOX_FACTOR, ENERGY_FACTOR, LEFT_BOX, ROSE, first_divergence
from consensus.problem.law import History, run_all_to_all
from scenarios import load_scenario
from swarm_util import read_summary, swarm

#: The two commands of issue 23: huge but finite numbers (ring), an overflow (fig4b on a cycle).
COMMANDS = {
    "ring": ("swarm-uav-ugv-ring-3d", ["control.step=80", "control.steps=60"]),
    "fig4b-cycle": ("fig4b-ellipse-2d-n3", ["network.graph=cycle", "control.step=50", "control.steps=40"]),
}


def _energy(law, positions):
    """V = k_I ||G||^2 + k_E V_E of every placement, from the law's own measures."""
    rows = np.array([law.measures(s) for s in positions])
    return law.k_I * rows[:, 0] + law.k_E * rows[:, 2]


def _first_above(law, c, dim, positions):
    """The first step whose V exceeds the threshold, found from the placements (None if none)."""
    with np.errstate(over="ignore", invalid="ignore"):
        V = _energy(law, positions)
    limit = ENERGY_FACTOR * (V[0] + lower_bound(c, dim))
    high = np.flatnonzero(~(V <= limit))
    return int(high[0]) if high.size else None


def _step_of(reason):
    assert reason.startswith("diverged at step "), reason
    return int(reason.split()[3].rstrip(":"))


def _uncut_reference(name, sets):
    """The reference engine's history before any cut, and the first step V rose too far in it."""
    sc = load_scenario(name, sets)
    law = sc.law()
    with np.errstate(over="ignore", invalid="ignore"):
        history = (run_all_to_all(law, sc.positions, sc["control"]["steps"]) if sc.all_to_all
                   else run_distributed_reference(sc, law))
    return sc, history, _first_above(law, sc.c, sc.dim, history.positions)


@pytest.mark.parametrize("command", sorted(COMMANDS))
@pytest.mark.parametrize("engine", ["reference", "vectorized"])
def test_in_process_engines_fail_the_issue_commands_at_the_energy_step(command, engine):
    name, sets = COMMANDS[command]
    sc, uncut, expected = _uncut_reference(name, sets)
    assert expected is not None and expected < uncut.steps + 1
    result = (run_reference if engine == "reference" else run_vectorized)(load_scenario(name, sets))
    h = sc["control"]["step"]
    assert result.status == "failed"
    assert result.reason == f"diverged at step {expected}: lower control.step (now {h:g}); {ROSE}"
    assert result.swarm.steps == expected - 1   # the steps before it, kept
    assert np.array_equal(result.swarm.positions, uncut.positions[:expected])
    assert np.isfinite(result.swarm.positions).all()


@pytest.mark.slow
@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_processes_engine_fails_the_issue_commands_like_the_reference(command, tmp_path):
    name, sets = COMMANDS[command]
    ref = run_reference(load_scenario(name, sets))
    args = [a for s in sets + ["network.timeout_s=60"] for a in ("--set", s)]
    done = swarm("run", name, *args, "--out", tmp_path / "p", "--no-plots", "--quiet", timeout=300)
    assert done.returncode == 1, done.stderr
    s = read_summary(tmp_path / "p")
    assert s["status"] == "failed" and s["reason"] == ref.reason and s["steps"] == ref.swarm.steps
    assert s["steps_to_1e-6"] is None
    npz = np.load(tmp_path / "p" / "trajectory.npz")
    assert np.array_equal(npz["positions"], ref.swarm.positions)


@pytest.mark.parametrize("engine", ["reference", "vectorized"])
def test_a_slow_divergence_is_caught_where_v_passes_the_factor(engine):
    # ring 3D on its cycle, h = 2: V grows by about 10 a step and stays finite for 80 steps.
    sets = ["control.step=2", "control.steps=80"]
    sc, uncut, expected = _uncut_reference("swarm-uav-ugv-ring-3d", sets)
    law = sc.law()
    V = _energy(law, uncut.positions)
    assert uncut.diverged_at is None and np.isfinite(uncut.positions).all() and uncut.steps == 80
    growth = V[3:20] / V[2:19]
    assert np.all((growth > 3) & (growth < 30)), growth   # a slow divergence: ~10x a step
    result = (run_reference if engine == "reference" else run_vectorized)(load_scenario("swarm-uav-ugv-ring-3d", sets))
    assert result.status == "failed" and _step_of(result.reason) == expected > 2, result.reason
    assert result.swarm.steps == expected - 1
    assert np.array_equal(result.swarm.positions, uncut.positions[:expected])


@pytest.mark.parametrize("estimator", ["flow", "accelerated", "finite_time"])
def test_every_estimator_fails_the_overflowing_command_alike_on_both_in_process_engines(estimator):
    name, sets = COMMANDS["fig4b-cycle"]
    sets = sets + [f"network.estimator={estimator}"]
    sc, uncut, expected = _uncut_reference(name, sets)
    ref, vec = run_reference(load_scenario(name, sets)), run_vectorized(load_scenario(name, sets))
    assert ref.status == vec.status == "failed" and ref.reason == vec.reason
    assert _step_of(ref.reason) == expected and ref.swarm.steps == vec.swarm.steps == expected - 1
    assert np.allclose(ref.swarm.positions, vec.swarm.positions, rtol=1e-12, atol=0)


def test_animate_refuses_a_run_that_kept_only_its_start(tmp_path, capsys):
    # In this interpreter: tests/test_cli.py runs a diverging run and tests/test_view_commands.py
    # a refused view command through the real script.
    out = tmp_path / "run"
    done = main(["run", "fig4b-ellipse-2d-n3", "--set", "control.step=1e5", "--engine", "reference",
                 "--out", str(out), "--no-plots", "--quiet"])
    assert done == 1 and read_summary(out)["steps"] == 0, capsys.readouterr()
    capsys.readouterr()
    assert main(["animate", str(out), "--out", str(tmp_path / "one.gif")]) == 1
    err = capsys.readouterr().err
    assert "only its initial placement" in err, err
    assert not (tmp_path / "one.gif").exists()


def _flat(positions, v_e):
    k = len(v_e)
    return History(np.asarray(positions, dtype=float), np.ones(k), np.zeros(k), np.asarray(v_e, dtype=float))


def test_the_energy_and_box_thresholds_are_the_documented_ones():
    c, dim = np.ones(2), 2          # bound (sum c^2)^2 / d = 2
    still = np.zeros((12, 2, 2))
    still[:, 1, 0] = 1.0             # spread 1: the box is BOX_FACTOR
    # V(0) = k_I * 1 + k_E * 1 = 2: the limit is 1e6 * (2 + 2) = 4e6; V_E = 10^k passes it at k = 7.
    v_e = 10.0 ** np.arange(12)
    assert first_divergence(_flat(still, v_e), c, dim) == (7, ROSE)
    # k_E = 0.01: V = 1 + 10^(k-2), limit 1e6 * (1.01 + 2): first above at k = 9.
    assert first_divergence(_flat(still, v_e), c, dim, gains=(1.0, 0.01)) == (9, ROSE)
    moving = still.copy()
    moving[5:, 0, 0] = 1.01 * BOX_FACTOR
    assert first_divergence(_flat(moving, np.ones(12)), c, dim) == (5, LEFT_BOX)
    inside = still.copy()
    inside[5:, 0, 0] = 0.99 * BOX_FACTOR
    assert first_divergence(_flat(inside, np.ones(12)), c, dim) is None


@pytest.mark.parametrize("name", ["paper-tracking", "consensus-tracking-cycle8"])
def test_a_tracking_run_whose_sensors_fly_off_fails_alike_on_both_in_process_engines(name):
    # A moving target gives no energy to descend: the box of the start (and a finite estimate) judges.
    sets = ["control.step=80"]
    ref, vec = run_reference(load_scenario(name, sets)), run_vectorized(load_scenario(name, sets))
    assert ref.status == vec.status == "failed" and ref.reason == vec.reason
    assert "diverged at step " in ref.reason and "lower control.step (now 80); " + LEFT_BOX in ref.reason
    k = int(ref.reason.split("diverged at step ")[1].split(":")[0])
    for result in (ref, vec):
        kept = np.asarray(result.swarm.positions, dtype=float)
        s0 = kept[0]
        half = BOX_FACTOR * max(1.0, float(s0.max() - s0.min()))
        assert len(kept) == k and np.abs(kept - s0).max() <= half   # the steps before it, all inside
