"""The compiled kernels (uavplan/_kernels.py, issue 13) give the numpy code's numbers bit for bit:
search costs, exact costs after ``resolve``, the mutations' children (and the random draws they
consume), whole ACIGA runs; and ``UAVPLAN_KERNELS`` / ``kernels.for_command`` choose between them."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("numba")

from uavplan import _kernels, kernels  # noqa: E402

from uavplan.planning import aciga, compile_kernels  # noqa: E402
from uavplan.model.evaluate import RouteProblem, evaluate_population, search_costs  # noqa: E402
from uavplan.model.timing import CopterTiming  # noqa: E402

from tests.helpers import ROOT  # noqa: E402
from tests.test_evaluate import random_instance  # noqa: E402
from tests.test_search_costs import _ant_instance  # noqa: E402


def _both(fn):
    """``fn()`` with the numpy code, then with the kernels."""
    out = []
    for on in (False, True):
        with kernels.forced(on):
            out.append(fn())
    return out


def _same_costs(a, b):
    for f in ("cost", "exact", "S", "C"):
        assert getattr(a, f).tobytes() == getattr(b, f).tobytes(), f


def _instances(seed):
    pr, paths = _ant_instance(seed, n=80, tight=seed % 3 == 0)
    yield pr, paths
    yield RouteProblem(**{**_fields(pr), "objective": "flight-time"}), paths
    yield random_instance(seed % 1000)


def _fields(pr):
    return {f: getattr(pr, f) for f in pr.__dataclass_fields__ if f not in ("t_is0", "deadline_s")}


def test_row_sums_are_numpys_pairwise_sums():
    rng = np.random.default_rng(0)
    for m in range(1, kernels.MAX_NODES + 1):
        x = rng.standard_normal((50, m)) * 10.0 ** rng.integers(-9, 9, size=(50, m))
        want = np.add.reduce(x, axis=1)
        got = np.array([_kernels._row_sum(row, m) for row in x])
        assert got.tobytes() == want.tobytes(), m


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_search_costs_and_resolve_equal_the_numpy_code(seed):
    for pr, paths in _instances(seed):
        ref, got = _both(lambda: search_costs(pr, paths))
        _same_costs(ref, got)
        rows = np.flatnonzero(~ref.exact)
        for sc in (ref, got):
            with kernels.forced(sc is got):
                sc.resolve(pr, rows[::2])
                sc.resolve(pr, ~sc.exact)
        _same_costs(ref, got)
        assert got.cost.tobytes() == evaluate_population(pr, paths).cost.tobytes()


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([2, 4, 7]))
def test_group_minima_and_the_best_so_far_equal_the_numpy_code(seed, width):
    pr, paths = _ant_instance(seed, n=120, tight=seed % 2 == 0)
    paths = np.concatenate([paths, paths[::3]])  # exact ties: the first of equal costs wins
    rng = np.random.default_rng(seed)
    n = len(paths) // width * width
    groups = rng.permutation(len(paths))[:n].reshape(-1, width)
    ref = evaluate_population(pr, paths).cost

    def run():
        sc = search_costs(pr, paths)
        w = aciga.resolve_min(pr, sc, groups)
        chosen = sc.exact.copy()
        # The best so far: the population's best, above it, and exactly at it.
        best = [aciga._improves(pr, sc, b) for b in (np.inf, float(ref.min()) + 1e-6, float(ref.min()))]
        return w, chosen, best, sc.cost[sc.exact], sc.exact

    (w0, ch0, b0, c0, e0), (w1, ch1, b1, c1, e1) = _both(run)
    assert np.array_equal(w0, w1) and np.array_equal(w1, np.argmin(ref[groups], axis=1))
    assert np.array_equal(ch0, ch1)  # the same rows resolved: W only where the numpy code computes it
    assert b0 == b1 and b1[0] == int(np.argmin(ref)) and b1[2] is None
    assert np.array_equal(e0, e1) and c0.tobytes() == c1.tobytes()


def test_invalid_paths_raise_instead_of_reading_out_of_bounds(tiny_problem):
    with kernels.forced(True):
        for bad in ([0, 1, 2, 1, 2, 0], [0, 1, 0, 2, 3, 0]):  # node 3 missing; the base inside
            with pytest.raises(ValueError, match="search_costs"):
                search_costs(tiny_problem, np.array([bad], dtype=np.int64))
        with pytest.raises(IndexError):  # an unknown node: the step times' gather refuses it first
            search_costs(tiny_problem, np.array([[0, 1, 2, 9, 3, 0]], dtype=np.int64))


def test_search_costs_with_turn_dependent_timing_equal_the_numpy_code(p15_scenario):
    pr = RouteProblem.from_scenario(p15_scenario, steps=22)
    pr = RouteProblem(**{**_fields(pr), "timing": CopterTiming().bind(pr.pos_xy, pr.speed_mps, 40.0)})
    rng = np.random.default_rng(1)
    paths = aciga.ant_paths(pr, rng, 300)
    ref, got = _both(lambda: search_costs(pr, paths))
    _same_costs(ref, got)
    with kernels.forced(True):
        got.resolve(pr, np.arange(len(paths)))
    assert got.cost.tobytes() == evaluate_population(pr, paths).cost.tobytes()


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["default", "paper"]), st.sampled_from([0.0, 0.5, 1.0]))
def test_offspring_equal_the_numpy_code_and_draw_the_same_numbers(seed, operators, prob):
    pr, paths = _ant_instance(seed, n=40, tight=False)
    leg = aciga.leg_times(pr) if operators == "default" else None

    def run():
        rng = np.random.default_rng(seed)
        kids = aciga.offspring(paths, rng, operators, pr.m, prob, prob, leg)
        return kids, rng.random(3)

    (ref, ref_next), (got, got_next) = _both(run)
    assert np.array_equal(ref, got)
    assert ref_next.tobytes() == got_next.tobytes()


@pytest.mark.parametrize("operators", ["default", "paper"])
def test_aciga_returns_the_same_path_cost_and_history(p15_problem, operators):
    for seed in (0, 7):
        ref, got = _both(
            lambda: aciga.solve(p15_problem, np.random.default_rng(seed), pop_size=400, generations=40, operators=operators)
        )
        assert np.array_equal(ref.path, got.path)
        assert ref.history == got.history


def test_the_environment_variable_and_the_node_limit_choose_the_numpy_code():
    """0: never the kernels; 1: from the first call; auto: the numpy code for the first LOAD_AFTER_S of
    planning (a small problem never pays the ~0.75 s load), then the kernels; never above MAX_NODES."""
    code = (
        "import time; from uavplan import kernels; first = kernels.get(5) is None; "
        "time.sleep(kernels.LOAD_AFTER_S + 0.05); print(first, kernels.get(5) is None, kernels.get(kernels.MAX_NODES + 1) is None)"
    )
    for value, want in (("0", "True True True"), ("1", "False False True"), ("auto", "True False True")):
        out = subprocess.run(
            [sys.executable, "-c", code],
            capture_output=True,
            text=True,
            check=True,
            cwd=ROOT,
            env={**os.environ, kernels.ENV: value},
        )
        assert out.stdout.split() == want.split(), value


def test_the_ready_marker_does_not_depend_on_the_interpreters_name(monkeypatch):
    """A venv's bin/python and bin/python3 (the console script's) are one interpreter sharing numba's
    cache: both find the same marker, so `uavplan plan` uses the kernels `python -m uavplan` compiled."""
    mk = kernels._marker()
    monkeypatch.setattr(sys, "executable", sys.executable + "3.11")
    assert kernels._marker() == mk


def test_a_planning_command_runs_the_numpy_code_until_the_kernels_are_compiled(tmp_path, monkeypatch):
    monkeypatch.setattr(kernels, "_marker_dir", lambda src: tmp_path)
    monkeypatch.delenv(kernels.ENV, raising=False)
    started = []
    monkeypatch.setattr(kernels, "_start_warm", lambda mk, compiler: started.append((mk, compiler)))
    mk = kernels._marker()
    assert mk is not None and not mk.exists() and mk.is_relative_to(tmp_path)
    with kernels.forced(True):
        with kernels.for_command(compile_kernels.MODULE):
            assert kernels.get(5) is None
            assert os.environ[kernels.ENV] == "0"  # worker processes inherit it
        assert started == [(mk, compile_kernels.MODULE)]
        assert kernels.ENV not in os.environ
        assert kernels.get(5) is _kernels
        assert compile_kernels.main([str(mk)]) == 0  # what the background process runs
        assert mk.exists() and not mk.with_suffix(".lock").exists()
        assert kernels.compiled()
        with kernels.for_command(compile_kernels.MODULE):
            assert kernels.get(5) is _kernels
        assert started == [(mk, compile_kernels.MODULE)]


def test_preload_loads_the_compiled_kernels_at_once_in_auto_mode(monkeypatch):
    """A caller about to start worker processes loads the kernels first (the forked workers inherit them; paper-43
    with two workers: 6.4 s with the lazy rule alone, 4.0 s so); only from numba's cache, never compiling there."""
    monkeypatch.delenv(kernels.ENV, raising=False)
    with kernels.forced(False):
        kernels._loaded.clear()
        monkeypatch.setattr(kernels, "compiled", lambda: False)
        kernels.preload()
        assert kernels._loaded == []  # not compiled: nothing loaded (the lazy rule decides later)
        monkeypatch.setattr(kernels, "compiled", lambda: True)
        kernels.preload()
        assert kernels._loaded == [_kernels] and kernels.get(5) is _kernels
