"""Range links on the reference engine: conservation through link changes, the rule recomputed
from the trajectory, the split failure, the engines that refuse it, and fixed links unchanged."""

import csv
import json
import math

import numpy as np
import pytest

from agents.cli import main
from agents.engines.reference import run_reference
from scenarios import load_scenario, validate
from swarm_util import write_scenario

N = 30


def moving_swarm(estimator="flow", *, radius=4.0, hysteresis=0.1, steps=50, keep_connected=True, faults=None):
    """Thirty sensors packed in a strip beside the target: they fan out around it, travelling
    several radii, so their links keep going down and coming up."""
    rng = np.random.default_rng(1)
    s0 = np.column_stack([rng.uniform(3.0, 9.0, N), rng.uniform(-1.5, 1.5, N)])
    net = {"graph": "proximity", "radius": radius, "links": "range", "hysteresis": hysteresis,
           "keep_connected": keep_connected, "estimator": estimator, "rounds_per_step": 3}
    raw = {"name": f"range-{estimator}", "dim": 2, "target": {"position": [0.0, 0.0]},
           "sensors": {"positions": s0.tolist()}, "control": {"steps": steps, "step": 0.05}, "network": net}
    if faults is not None:
        raw["faults"] = faults
    return validate(raw)


def rule_links(positions, radius, hysteresis, alive=None):
    """The links of every record, recomputed pair by pair in plain Python from the positions."""
    r2, R2 = radius * radius, (radius + hysteresis) * (radius + hysteresis)
    out, up = [], set()
    for k, s in enumerate(positions):
        s = [tuple(float(v) for v in row) for row in s]
        now = set()
        for i in range(len(s)):
            for j in range(i + 1, len(s)):
                if alive is not None and not (alive[k][i] and alive[k][j]):
                    continue
                d2 = 0.0
                for a, b in zip(s[i], s[j]):
                    d2 += (a - b) * (a - b)
                if d2 <= r2 or ((i, j) in up and d2 <= R2):
                    now.add((i, j))
        out.append(now)
        up = now
    return out


def components(links, nodes):
    """Connected components of ``links`` over ``nodes`` (sorted lists), by depth-first search."""
    adj = {i: set() for i in nodes}
    for i, j in links:
        adj[i].add(j)
        adj[j].add(i)
    seen, comps = set(), []
    for i in sorted(nodes):
        if i in seen:
            continue
        stack, comp = [i], []
        seen.add(i)
        while stack:
            v = stack.pop()
            comp.append(v)
            for w in adj[v] - seen:
                seen.add(w)
                stack.append(w)
        comps.append(sorted(comp))
    return sorted(comps)


@pytest.mark.parametrize("estimator", ["flow", "dac"])
def test_sum_of_states_is_sum_of_local_terms_through_hundreds_of_link_changes(estimator):
    sc = moving_swarm(estimator)
    res = run_reference(sc)
    assert res.status == "completed", res.reason
    H = res.swarm
    assert H.links.changes() >= 100
    law = sc.law()
    for k, s in enumerate(H.positions):
        G = law.G(s)  # sum_i phi_i, computed anew from the positions
        total = H.G_hat[k].sum(axis=0) / N  # sum_i x_i (G_hat_i = n x_i)
        assert np.abs(total - G).max() <= 1e-12 * np.abs(G).max(), k


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("range") / "run"
    path = write_scenario(moving_swarm(), str(out.parent))
    assert main(["run", path, "--engine", "reference", "--out", str(out), "--no-plots"]) == 0
    return out


def _timeseries(out):
    with open(out / "timeseries.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def test_the_links_of_every_step_are_the_rule_at_its_starting_positions(folder):
    summary = json.loads((folder / "summary.json").read_text())
    with np.load(folder / "trajectory.npz") as z:
        positions, pairs, steps = z["positions"], z["edge_pairs"], z["edge_steps"]
    expected = rule_links(positions, 4.0, 0.1)
    got = [set() for _ in expected]
    for (i, j), (first, last) in zip(pairs.tolist(), steps.tolist()):
        for k in range(first, last + 1):
            assert (i, j) not in got[k]
            got[k].add((i, j))
    assert got == expected
    changes = sum(len(a ^ b) for a, b in zip(expected, expected[1:]))
    net = summary["network"]
    assert changes >= 100
    assert (net["links"], net["edge_changes"]) == ("range", changes)
    assert (net["edges_min"], net["edges_max"]) == (min(map(len, expected)), max(map(len, expected)))
    assert [int(r["edges"]) for r in _timeseries(folder)] == [len(e) for e in expected]
    # flow sends one message a round: the 40-byte header, a labelled 2 x 2 block for each of the
    # step's links, and its position (2 numbers); three rounds a step over the links of the step
    d, sent = 2, 0
    for links in expected[:-1]:
        degree = [0] * N
        for i, j in links:
            degree[i] += 1
            degree[j] += 1
        sent += 3 * sum(40 + 8 * (g * (1 + d * d) + d) for g in degree)
    assert (net["messages_sent"], net["bytes_sent"]) == (3 * N * (len(expected) - 1), sent)
    import io

    from agents.view.show import show

    buf = io.StringIO()
    assert show(folder, file=buf) == 0
    assert buf.getvalue().splitlines()[0].endswith(
        f"range links: {net['edges_min']} to {net['edges_max']}, {changes} changes]: completed")


def test_the_mcap_scene_and_the_animation_read_the_links_of_each_step(folder):
    from agents.record.source import FolderFrames
    from agents.view.folder import load_run
    from agents.view.scene import Scene

    frames = FolderFrames(folder)
    with np.load(folder / "trajectory.npz") as z:
        positions = z["positions"]
    expected = rule_links(positions, 4.0, 0.1)
    for k in (0, 1, 7, len(expected) - 1):
        assert set(frames.edges_at(k)) == expected[k]
    scene = Scene(load_run(folder), positions, np.ones(positions.shape[:2], dtype=bool))
    for k in (0, 12):
        scene.draw(k)
        drawn = {tuple(np.round(seg, 12).ravel()) for seg in scene.edge_lines.get_segments()}
        assert drawn == {tuple(np.round(positions[k][[i, j]], 12).ravel()) for i, j in expected[k]}


def _format(comps):
    parts = []
    for comp in comps:
        runs, start = [], comp[0]
        for a, b in zip(comp, comp[1:] + [None]):
            if b != a + 1:
                runs.append(f"{start}..{a}" if a > start else f"{a}")
                start = b
        parts.append("[" + ", ".join(runs) + "]")
    return "[" + ", ".join(parts) + "]"


def test_a_split_range_graph_fails_the_run_and_keeps_the_steps_done(tmp_path, capsys):
    sc = moving_swarm(radius=2.0, keep_connected=False, steps=300)
    path, out = write_scenario(sc, str(tmp_path)), tmp_path / "run"
    assert main(["run", path, "--engine", "reference", "--out", str(out), "--no-plots"]) == 1
    summary = json.loads((out / "summary.json").read_text())
    with np.load(out / "trajectory.npz") as z:
        positions = z["positions"]
    links = rule_links(positions, 2.0, 0.1)
    split = [k for k, e in enumerate(links) if len(components(e, range(N))) > 1]
    assert split and split[0] == len(positions) - 1 > 0  # stopped at the first split step
    k = split[0]
    assert summary["status"] == "failed" and summary["steps"] == k
    assert summary["reason"] == (f"the range graph split at step {k} into components "
                                 f"{_format(components(links[k], range(N)))}: raise network.radius or set "
                                 "network.keep_connected = true")
    assert len(_timeseries(out)) == k + 1
    assert json.loads((out / "status.json").read_text())["status"] == "failed"


def test_a_crashed_sensor_has_no_links_and_the_survivors_keep_their_sum():
    sc = moving_swarm(faults={"crashes": [{"agent": 4, "step": 20}]}, steps=60)
    res = run_reference(sc)
    assert res.status == "completed", res.reason
    H, law = res.swarm, sc.law()
    # record k is the placement at the start of step k; sensor 4 takes no part from step 20 on
    assert not H.alive[21:, 4].any() and H.alive[:21, 4].all()
    part = np.ones(H.alive.shape, dtype=bool)
    part[20:, 4] = False
    expected = rule_links(H.positions, 4.0, 0.1, alive=part)
    assert any(4 in pair for pair in expected[19]) and expected != rule_links(H.positions, 4.0, 0.1)
    for k in range(len(expected)):
        assert {tuple(p) for p in H.links.at(k).tolist()} == expected[k], k
    live = [i for i in range(N) if i != 4]
    g = H.positions[-1][live] - law.p
    g /= np.linalg.norm(g, axis=1, keepdims=True)
    G = np.einsum("i,ij,ik->jk", law.c[live] ** 2, g, g)  # sum of the survivors' phi_i
    total = H.G_hat[-1][live].sum(axis=0) / len(live)
    assert np.abs(total - G).max() <= 1e-12 * np.abs(G).max()


def test_a_radius_beyond_the_swarm_runs_as_the_fixed_graph():
    # the ellipse's major axis is 10: every link is up at every step
    for estimator in ("dac", "flow"):
        base = ['network.graph="proximity"', "network.radius=10.5", f'network.estimator="{estimator}"',
                "control.steps=150"]
        fixed = run_reference(load_scenario("swarm-star-ellipse-2d-n7", base))
        ranged = run_reference(load_scenario("swarm-star-ellipse-2d-n7", [*base, 'network.links="range"']))
        assert ranged.swarm.links.changes() == 0 and len(ranged.swarm.links.at(0)) == 21
        assert np.abs(ranged.swarm.positions - fixed.swarm.positions).max() <= 1e-6


@pytest.mark.slow
def test_links_that_come_up_reach_an_optimum_as_the_fixed_path_does():
    # fig4c's optimum has a diameter below 6.45; its start is a path 0-1-2-3 at that radius
    base = ['network.graph="proximity"', "network.radius=6.45", "control.steps=3000"]
    fixed = run_reference(load_scenario("fig4c-ellipse-2d-n4", base))
    ranged = run_reference(load_scenario("fig4c-ellipse-2d-n4", [*base, 'network.links="range"']))
    links = ranged.swarm.links
    assert len(links.at(0)) == 3 and len(links.at(links.records - 1)) == 6
    for res in (fixed, ranged):
        assert res.status == "completed" and res.swarm.optimality_error[-1] <= 1e-6
    assert math.isclose(ranged.swarm.objective[-1], fixed.swarm.objective[-1], rel_tol=1e-9)


#: The star without faults runs in the whole suite; the ring with lost messages in both.
@pytest.mark.parametrize("name", [pytest.param("swarm-star-ellipse-2d-n7", marks=pytest.mark.slow), "faults-cycle8-loss"])
def test_fixed_links_keep_every_bit(name):
    plain = run_reference(load_scenario(name))
    fixed = run_reference(load_scenario(name, ['network.links="fixed"']))
    assert np.array_equal(plain.swarm.positions, fixed.swarm.positions)
    assert np.array_equal(plain.swarm.G_hat, fixed.swarm.G_hat)
    assert plain.swarm.links is None and fixed.swarm.links is None


def test_link_record_counts_and_cut():
    from consensus.network.link_record import LinkRecord

    sets = [[(0, 1)], [(0, 1), (1, 2)], [(1, 2)], [(0, 1), (1, 2)], [(0, 1), (1, 2)]]
    rec = LinkRecord.from_sets(sets)
    assert rec.counts().tolist() == [1, 2, 1, 2, 2]
    assert rec.changes() == 3  # (1, 2) up at 1; (0, 1) down at 2, up at 3
    assert [sorted(map(tuple, rec.at(k).tolist())) for k in range(5)] == [sorted(s) for s in sets]
    short = rec.cut(2)
    assert short.records == 3 and short.counts().tolist() == [1, 2, 1] and short.changes() == 2


def test_the_live_views_take_the_links_of_each_step_as_reported():
    from agents.record.live import FoxgloveHub
    from agents.view.model import LiveModel

    sc = moving_swarm(steps=5)
    model = LiveModel(sc, 0, meta=False)
    start = [list(p) for p in sc.range_links().pairs.tolist()]
    assert model.edges_at(0) == start
    model.set_links(2, [(4, 1), (0, 3)])
    assert model.edges_at(1) == start and model.edges_at(2) == model.edges_at(4) == [[0, 3], [1, 4]]
    model.departed.add(3)
    assert model.edges_at(3) == [[1, 4]]
    # the live Foxglove server draws the links the monitor's snapshot carries
    from agents.transport import wire
    from agents.transport.snapshotcodec import decode_snapshot, encode_snapshot

    s = np.asarray(sc.positions, dtype=float)
    raw = encode_snapshot(7, 3, {"optimality_error": 1.0}, s, links=[(1, 4), (2, 9)])
    snap = decode_snapshot(wire.decode(raw, 7), sc.n, 2, False, links=True)
    assert snap.links.tolist() == [[1, 4], [2, 9]] and np.array_equal(snap.positions, s)
    frame = FoxgloveHub(None, None, sc).frame(snap)
    assert frame.edges == [(1, 4), (2, 9)] and frame.numbers["edges"] == 2
    with pytest.raises(wire.Dropped):  # links where none are expected
        decode_snapshot(wire.decode(raw, 7), sc.n, 2, False)
    bad = encode_snapshot(7, 3, {}, s, links=[(1, sc.n)])
    with pytest.raises(wire.Dropped):
        decode_snapshot(wire.decode(bad, 7), sc.n, 2, False, links=True)


def test_an_engine_that_gathers_its_links_attaches_them_as_the_reference_does():
    from consensus.network.link_record import with_links

    res = run_reference(moving_swarm(steps=20))
    H = res.swarm
    sets = [{tuple(p) for p in H.links.at(k).tolist()} for k in range(len(H.objective))]
    again = with_links(H, sets).links
    assert np.array_equal(again.pairs, H.links.pairs) and np.array_equal(again.steps, H.links.steps)
    with pytest.raises(ValueError):
        with_links(H, sets[:-1])


def test_a_crash_that_splits_the_range_graph_fails_the_run_at_its_step():
    raw = {"name": "range-line", "dim": 2, "target": {"position": [0.0, 0.0]},
           "sensors": {"positions": [[5.0, 0.0], [6.0, 0.5], [7.0, 1.0]]}, "control": {"steps": 10},
           "network": {"graph": "proximity", "radius": 1.2, "links": "range", "hysteresis": 0.1},
           "faults": {"crashes": [{"agent": 1, "step": 3}]}}
    res = run_reference(validate(raw))
    assert res.status == "failed" and res.swarm.steps == 3
    assert res.reason == ("the range graph split at step 3 into components [[0], [2]]: raise network.radius "
                          "or set network.keep_connected = true")
    assert {tuple(p) for p in res.swarm.links.at(2).tolist()} == {(0, 1), (1, 2)}
    assert len(res.swarm.links.at(3)) == 0
