"""Range links on the processes engine (real processes, real Zenoh) against the reference engine.

Every sensor decides its links at the start of each step from the positions it heard; the
reference engine decides them in one process from its own positions: the two must give the
same bits (np.array_equal of positions and G_hat) and the same record of links.
"""

import tomllib

import numpy as np
import pytest

from agents.engines.launcher import run_processes
from agents.engines.reference import run_reference
from agents.monitor.range_watch import RangeWatch
from agents.plan import plan_run
from scenarios import dump_toml, validate
from swarm_util import explain, make_scenario, random_positions

N = 30


def _range(estimator, steps, *, n=N, seed=1, radius=3.0, hysteresis=0.2, keep_connected=True, faults=None):
    sc = make_scenario(f"range-{estimator}", random_positions(n, 2, seed=seed), [0.5, -0.3],
                       control={"k_I": 2.0, "step": 0.05, "steps": steps},
                       network={"graph": "proximity", "radius": radius, "estimator": estimator, "rounds_per_step": 2,
                                "links": "range", "hysteresis": hysteresis, "keep_connected": keep_connected,
                                "timeout_s": 20.0})
    if faults is None:
        return sc
    return validate({**tomllib.loads(dump_toml(sc.resolved)), "faults": faults})


def _same_links(got, ref):
    a, b = got.swarm.links, ref.swarm.links
    assert a.summary_fields() == b.summary_fields()
    assert np.array_equal(a.pairs, b.pairs) and np.array_equal(a.steps, b.steps)
    return b.summary_fields()


@pytest.mark.slow
@pytest.mark.parametrize("estimator", ["flow", "dac"])
def test_a_range_run_of_30_sensors_is_the_reference_bit_for_bit(estimator):
    sc = _range(estimator, 100, hysteresis=0.2 if estimator == "flow" else 0.05)
    ref = run_reference(sc)
    got = run_processes(sc, quiet=True)
    assert got.status == "completed" and ref.status == "completed", explain(got)
    assert np.array_equal(got.swarm.positions, ref.swarm.positions), explain(got)
    assert np.array_equal(got.swarm.G_hat, ref.swarm.G_hat), explain(got)
    fields = _same_links(got, ref)
    assert fields["edge_changes"] >= 50, fields
    assert got.extra["messages"]["dropped_total"] == 0, got.extra["messages"]


@pytest.mark.slow
@pytest.mark.parametrize("estimator", ["flow", "dac"])
def test_a_crash_is_a_link_down_for_good_on_both_engines(estimator):
    victim, at = 7, 40
    sc = _range(estimator, 100, hysteresis=0.2 if estimator == "flow" else 0.05,
                faults={"crashes": [{"agent": victim, "step": at, "mode": "exit"}]})
    ref = run_reference(sc)
    got = run_processes(sc, quiet=True)
    assert got.status == "completed" and ref.status == "completed", explain(got)
    (gone,) = got.extra["faults"]["departed"]
    assert gone["agent"] == victim and gone["last_step"] == at, gone
    assert np.array_equal(got.swarm.positions, ref.swarm.positions), explain(got)
    # Every live sensor's estimate, bit for bit; the departed one's up to its last report
    # (after it, each engine shows its last estimate in its own scale: no number of the run).
    alive = ref.swarm.alive
    assert np.array_equal(alive, got.swarm.alive)
    assert np.array_equal(got.swarm.G_hat[alive], ref.swarm.G_hat[alive])
    assert np.array_equal(got.swarm.G_hat[:at + 1, victim], ref.swarm.G_hat[:at + 1, victim])
    fields = _same_links(got, ref)
    assert fields["edge_changes"] >= 50, fields
    assert victim not in got.swarm.links.at(at + 1)  # no link from its departure on


@pytest.mark.slow
def test_a_split_fails_both_engines_at_the_same_step_with_the_same_reason():
    sc = _range("flow", 200, n=12, seed=2, radius=4.3158, hysteresis=0.0, keep_connected=False)
    ref = run_reference(sc)
    got = run_processes(sc, quiet=True)
    assert ref.status == "failed" and "the range graph split at step" in ref.reason, ref.reason
    assert got.status == "failed" and got.reason == ref.reason, explain(got)
    assert np.array_equal(got.swarm.positions, ref.swarm.positions)
    assert np.array_equal(got.swarm.G_hat, ref.swarm.G_hat)
    _same_links(got, ref)


class _Reported:
    """What the monitor's collector holds of a run: every step's positions, nobody gone."""

    def __init__(self, positions):
        self.positions, self.gone_after = positions, {}
        self.complete, self.converged_at = len(positions) - 1, None


def test_the_monitor_recomputes_the_reference_links_from_the_positions():
    sc = _range("flow", 60, hysteresis=0.1)
    ref = run_reference(sc)
    watch = RangeWatch(plan_run(sc))
    reported = _Reported(ref.swarm.positions)
    assert watch.follow(reported, final=True) == ""
    record = watch.record(reported, len(ref.swarm.positions))
    assert record.summary_fields() == ref.swarm.links.summary_fields()
    assert record.summary_fields()["edge_changes"] > 0
    assert np.array_equal(record.pairs, ref.swarm.links.pairs) and np.array_equal(record.steps, ref.swarm.links.steps)
