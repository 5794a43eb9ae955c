"""Campaigns: seeds, bitwise equality across executors, resumption, corruption, bad input."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest

from agents.campaign import campaign_from_dict, campaign_status, run_campaign
from agents.campaign.chunks import chunk_seed, tasks
from agents.campaign.report import build_report
from agents.campaign.store import ChunkStore, StoreMismatchError

# a 2 x 2 map, two controllers, 2 chunks of 8 episodes of 80 steps: 16 chunks, a few s
SMALL = {"axes": {"hs": [0.3, 1.0], "tp": [6.0, 10.0]}, "controllers": ["zero", "lqr"],
         "episodes": 16, "chunk_size": 8, "horizon_steps": 80,
         "event": {"quantity": "alpha", "threshold": 0.05}, "compare": ["lqr", "zero"],
         "budget": 0.2, "seed": 7}


def small(tmp_path, name="c.yaml", **changes):
    return campaign_from_dict({**SMALL, **changes, "store": str(tmp_path / "store")},
                              tmp_path / name)


def stored(spec):
    """Every chunk's arrays in key order."""
    store = ChunkStore(spec)
    return {t.key: store.read(t) for t in tasks(spec)}


def test_chunk_seeds_are_distinct_and_do_not_depend_on_the_controller(tmp_path):
    spec = small(tmp_path)
    ts = tasks(spec)
    by_cell_chunk = {}
    for t in ts:
        by_cell_chunk.setdefault((t.cell, t.chunk), set()).add(t.seed)
    assert all(len(s) == 1 for s in by_cell_chunk.values())  # paired across controllers
    seeds = [next(iter(s)) for s in by_cell_chunk.values()]
    assert len(set(seeds)) == len(seeds)
    assert chunk_seed(7, 3, 1) == chunk_seed(7, 3, 1) != chunk_seed(8, 3, 1)
    assert len(ts) == 4 * 2 * 2


def test_resume_and_truncated_chunk(tmp_path):
    spec = small(tmp_path)
    first = run_campaign(spec, progress=False, max_chunks=5)
    assert (first.computed, first.completed) == (5, False)
    status = campaign_status(spec)
    assert (status["done"], status["missing"]) == (5, 11)
    second = run_campaign(spec, progress=False)
    assert (second.already_done, second.computed, second.completed) == (5, 11, True)
    reference = stored(spec)
    # a truncated chunk file is detected and recomputed, bitwise the same
    victim = ChunkStore(spec).file(tasks(spec)[3])
    victim.write_bytes(victim.read_bytes()[: victim.stat().st_size // 2])
    assert campaign_status(spec)["corrupt"] == [str(victim)]
    third = run_campaign(spec, progress=False)
    assert (third.already_done, third.computed) == (15, 1)
    assert third.corrupt_recomputed == [str(victim)]
    again = stored(spec)
    for key, arrays in reference.items():
        for name, a in arrays.items():
            np.testing.assert_array_equal(a, again[key][name], strict=True)
    # chunk order does not matter: a store filled in reverse order is the same bytes
    rev = small(tmp_path, store=str(tmp_path / "rev"))
    object.__setattr__(rev, "store", str(tmp_path / "rev"))
    store = ChunkStore(rev)
    from agents.campaign.chunks import run_chunk

    for t in reversed(tasks(rev)):
        store.write(t, run_chunk(rev, t))
    for key, arrays in stored(rev).items():
        for name, a in arrays.items():
            np.testing.assert_array_equal(a, reference[key][name], strict=True)


def test_report_statistics(tmp_path):
    spec = small(tmp_path)
    run_campaign(spec, progress=False)
    rep = build_report(spec)
    assert rep.completed
    for row in rep.cells:
        assert row["n"] == spec.episodes
        assert row["low"] <= row["estimate"] <= row["high"]
        assert row["operable"] == (row["high"] < spec.budget)
    # paired: the difference is the difference of the two proportions of the same cell
    p = {(r["cell"], r["controller"]): r["estimate"] for r in rep.cells}
    for d in rep.difference:
        assert d["difference"] == pytest.approx(p[d["cell"], "lqr"] - p[d["cell"], "zero"])
        assert d["significant"] == (d["low"] > 0 or d["high"] < 0)
    # the uncontrolled crane swings beyond 0.05 rad in these seas; the LQR cuts that
    assert all(p[c, "zero"] > p[c, "lqr"] for c in range(4))
    files = rep.write(tmp_path / "report")
    assert set(files) == {"figure", "markdown", "json"}


@pytest.mark.slow
def test_local_cluster_two_workers_is_bitwise_in_process(tmp_path):
    pytest.importorskip("distributed")
    from agents.campaign.executors import DaskExecutor

    ref = small(tmp_path, store=str(tmp_path / "inproc"))
    object.__setattr__(ref, "store", str(tmp_path / "inproc"))
    run_campaign(ref, progress=False)
    spec = small(tmp_path, store=str(tmp_path / "dask"))
    object.__setattr__(spec, "store", str(tmp_path / "dask"))
    run = run_campaign(spec, DaskExecutor(local_workers=2), progress=False)
    assert run.completed and run.n_workers == 2 and run.computed == 16
    a, b = stored(ref), stored(spec)
    for key in a:
        for name in a[key]:
            np.testing.assert_array_equal(a[key][name], b[key][name], strict=True)


# --- bad input -----------------------------------------------------------------------------
def test_unknown_axis(tmp_path):
    with pytest.raises(ValueError, match="unknown axis 'wind'"):
        small(tmp_path, axes={"hs": [1.0], "wind": [3.0]})


def test_unknown_controller(tmp_path):
    with pytest.raises(ValueError, match="unknown controller 'pid'"):
        small(tmp_path, controllers=["zero", "pid"])


def test_empty_axis(tmp_path):
    with pytest.raises(ValueError, match="axes.tp is empty"):
        small(tmp_path, axes={"hs": [1.0], "tp": []})


def test_store_of_another_campaign_is_refused_naming_both(tmp_path):
    a = small(tmp_path, name="a.yaml")
    ChunkStore(a)
    b = small(tmp_path, name="b.yaml", seed=8)
    with pytest.raises(StoreMismatchError) as err:
        ChunkStore(b)
    assert "a.yaml" in str(err.value) and "b.yaml" in str(err.value)


def test_scheduler_that_does_not_answer(tmp_path):
    pytest.importorskip("distributed")
    from agents.campaign.executors import DaskExecutor, SchedulerUnreachableError

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.perf_counter()
    with pytest.raises(SchedulerUnreachableError, match=f"tcp://127.0.0.1:{port}"):
        DaskExecutor(address=f"tcp://127.0.0.1:{port}", timeout=2.0)
    assert time.perf_counter() - t0 < 30.0  # the timeout bounds the wait (generous: loaded CI)


def test_altered_chunk_fails_its_checks(tmp_path):
    spec = small(tmp_path, episodes=8, axes={"hs": [1.0], "tp": [8.0]}, controllers=["zero"],
                 compare=None)
    run_campaign(spec, progress=False)
    task = tasks(spec)[0]
    path = ChunkStore(spec).file(task)
    data = bytearray(path.read_bytes())
    values = ChunkStore(spec).read(task)["max_abs_x"].tobytes()
    at = bytes(data).find(values)
    assert at > 0
    data[at + 3] ^= 0xFF  # one flipped bit pattern inside the max |X| array
    path.write_bytes(bytes(data))
    from agents.campaign.store import CorruptChunkError

    with pytest.raises(CorruptChunkError, match=str(path.name)):
        ChunkStore(spec).read(task)


def test_example_campaign_file_and_cli_errors(tmp_path, capsys):
    from pathlib import Path

    from agents.campaign import load_campaign
    from offshore_gym.cli.app import main

    example = Path(__file__).resolve().parents[3] / "examples" / "campaign_small.yaml"
    spec = load_campaign(example)
    assert spec.shape == (3, 3) and spec.controllers == ("zero", "lqr")
    bad = tmp_path / "bad.yaml"
    bad.write_text("axes: {hs: [1.0], current: [0.5]}\ncontrollers: [zero]\n")
    assert main(["campaign", "status", str(bad)]) == 2
    assert "unknown axis 'current'" in capsys.readouterr().err


def test_a_benchmark_task_as_the_base(tmp_path):
    """task: Irregular gives its env (250 kN tagline, JONSWAP Hs 4 m Tp 11 s), its episode
    length, its steady window (from 50 s = 100 intervals of 0.5 s) and alpha_c = 0.1; an
    axis sweeps over the task's value."""
    spec = campaign_from_dict({"task": "Irregular", "axes": {"hs": [2.0, 3.0]},
                               "controllers": ["zero"], "store": str(tmp_path / "s")},
                              tmp_path / "t.yaml")
    assert spec.task == "Irregular-v1"
    assert (spec.horizon_steps, spec.transient_steps, spec.event) == (800, 100, ("alpha", 0.1))
    kw = spec.env_kwargs(spec.cells()[1])
    assert kw["max_tagline"] == 250000.0
    f = kw["forcing"]
    assert (f.noise, f.hs, f.tp, f.wave_amplitude) == ("jonswap", 3.0, 11.0, 0.0)
    with pytest.raises(ValueError, match="Nope"):
        campaign_from_dict({"task": "Nope", "axes": {"hs": [1.0]}, "controllers": ["zero"]})


def test_cli_scheduler_that_does_not_answer_is_a_usage_error(tmp_path, capsys):
    pytest.importorskip("distributed")
    from pathlib import Path

    from offshore_gym.cli.app import main

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    example = Path(__file__).resolve().parents[3] / "examples" / "campaign_small.yaml"
    code = main(["campaign", "run", str(example), "--scheduler", f"tcp://127.0.0.1:{port}",
                 "--timeout", "2", "--quiet"])
    assert code == 2
    assert "did not answer within 2 s" in capsys.readouterr().err


# --- rare-event campaigns ----------------------------------------------------------------
# two white-noise levels, the crane uncontrolled and with LQR, 40 s paths: P(max |alpha| >
# 0.03) is ~1e-1..1e-3 there; subset simulation with 100 samples per level
RARE = {"axes": {"sigma": [0.02, 0.05]}, "controllers": ["zero", "lqr"], "episodes": 100,
        "horizon_steps": 80, "event": {"quantity": "alpha", "threshold": 0.03},
        "method": "subset", "rare": {"max_levels": 4}, "budget": 0.05, "seed": 3}


def test_rare_campaign_is_one_chunk_per_cell_and_controller(tmp_path):
    from agents.campaign.chunks import RARE_STATUS, _controller
    from agents.rare_eval import rare_exceedance

    spec = campaign_from_dict({**RARE, "store": str(tmp_path / "store")}, tmp_path / "r.yaml")
    ts = tasks(spec)
    assert spec.n_chunks == 1 and len(ts) == 2 * 2
    assert {t.seed for t in ts if t.cell == 0} == {chunk_seed(3, 0, 0)}  # paired
    # interrupted after one chunk: it is kept, the next run computes the other three
    first = run_campaign(spec, progress=False, max_chunks=1)
    assert (first.computed, first.completed) == (1, False)
    second = run_campaign(spec, progress=False)
    assert (second.already_done, second.computed, second.completed) == (1, 3, True)
    # a chunk is the library call with the chunk's seed, bitwise
    t = ts[-1]
    arrays = ChunkStore(spec).read(t)
    kwargs = spec.env_kwargs(spec.cells()[t.cell])
    res = rare_exceedance(spec.env_id, _controller(t.controller, spec.env_id, kwargs), 0.03,
                          seed=t.seed, n=100, max_levels=4, split_start=True,
                          env_kwargs={**kwargs, "max_episode_steps": 80})
    assert arrays["probability"][0] == res.estimate.estimate
    assert RARE_STATUS[int(arrays["status"][0])] == "estimate"
    rep = build_report(spec)
    assert rep.completed and rep.difference is None
    by = {(r["cell"], r["controller"]): r for r in rep.cells}
    # physics: the LQR lowers the probability, more noise raises it
    for cell in (0, 1):
        assert by[cell, "lqr"]["estimate"] < by[cell, "zero"]["estimate"]
    assert by[0, "lqr"]["estimate"] < by[1, "lqr"]["estimate"]
    assert all(0.0 < r["low"] <= r["estimate"] <= r["high"] for r in rep.cells)
    assert "subset simulation (100 samples per level" in rep.markdown()
    # the fingerprint holds the rare settings; a Monte Carlo campaign's has none
    assert spec.content()["rare"] == {"k": None, "max_levels": 4, "p0": 0.1,
                                      "split_start": True}
    assert "rare" not in small(tmp_path).content()


@pytest.mark.parametrize("changes, match", [
    ({"event": {"quantity": "jump"}}, "event.quantity='jump'"),
    ({"rare": {"p0": 0.7}}, "rare.p0"),
    ({"rare": {"levels": 3}}, r"rare: unknown key\(s\) \['levels'\]"),
    ({"episodes": 105}, "whole divisor of episodes"),
    ({"rare": {"k": 5}}, "rare.k=5 is an AMS setting"),
    ({"method": "ams", "rare": {"k": 100}}, "k must be smaller than n_particles=100"),
    ({"method": "ams", "rare": {"max_levels": 0}}, "rare.max_levels"),
    ({"method": "mc"}, "rare: is only read with method subset or ams"),
    ({"method": "ams", "rare": {"split_start": True}}, "rare.split_start=true needs"),
])
def test_rare_campaign_bad_input_names_the_field(tmp_path, changes, match):
    with pytest.raises(ValueError, match=match):
        campaign_from_dict({**RARE, **changes, "store": str(tmp_path / "s")},
                           tmp_path / "r.yaml")
