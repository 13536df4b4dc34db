"""ACIGA (docs/MODEL.md §7): ant initialisation, mutations, the GA loop, validity and determinism."""

from __future__ import annotations


import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from uavplan.planning import aciga, baselines
from uavplan.errors import RouteError
from uavplan.model.evaluate import RouteProblem, check_path, evaluate_path, evaluate_population, is_valid_population
from uavplan.model.scenario import PlannerParams, load_scenario
from uavplan.model.timing import PaperTiming

from tests.helpers import MISSIONS


def make_problem(pos, periods, steps, speed=10.0, swap=30.0, objective="full", endurance=None):
    pos = np.vstack([[0.0, 0.0], np.asarray(pos, dtype=float)])
    return RouteProblem(
        node_ids=tuple(range(1, len(periods) + 1)),
        pos_xy=pos,
        period_s=np.asarray(periods, dtype=float),
        steps=steps,
        speed_mps=speed,
        swap_s=swap,
        timing=PaperTiming().bind(pos, speed),
        objective=objective,
        endurance_s=endurance,
    )


def random_problem(seed, m, extra, objective="full"):
    r = np.random.default_rng(seed)
    pos = r.uniform(-800, 800, size=(m, 2))
    periods = r.uniform(300, 1500, size=m)
    return make_problem(pos, periods, m + 2 + extra, objective=objective)


def assert_valid_solution(problem, sol):
    check_path(problem, sol.path)
    ref = evaluate_path(problem, sol.path)
    assert ref.path == sol.eval.path
    assert np.isclose(ref.objective, sol.eval.objective, rtol=1e-9, atol=1e-9) or (
        np.isinf(ref.objective) and np.isinf(sol.eval.objective)
    )


# --------------------------------------------------------------------------- ant colony


def test_ant_paths_are_all_valid(p15_problem):
    """Every ant path is valid: base at both ends, no equal neighbours, every node visited."""
    paths = aciga.ant_paths(p15_problem, np.random.default_rng(0), 500)
    assert paths.shape == (500, 22)
    assert is_valid_population(p15_problem, paths).all()


def test_ant_paths_forcing_rule_gives_permutations_when_k_is_tight():
    """With K = m + 2 the forcing rule makes every ant visit each node exactly once."""
    prob = random_problem(3, 8, 0)
    paths = aciga.ant_paths(prob, np.random.default_rng(1), 300)
    assert is_valid_population(prob, paths).all()
    assert (np.sort(paths[:, 1:-1], axis=1) == np.arange(1, 9)).all()


def test_ant_heuristic_prefers_near_long_waiting_nodes():
    """η = f/(d/v) (eq. 15) with the docs/MODEL.md §7 reading: from the base, a near node is chosen far more often."""
    prob = make_problem([[100, 0], [0, 2000]], [1e4, 1e4], 4)
    first = aciga.ant_paths(prob, np.random.default_rng(2), 2000)[:, 1]
    assert (first == 1).mean() > 0.8


def test_nearest_ants_are_valid_and_bounce_between_close_nodes():
    """The distance-only ants (default's second half) are valid and use close pairs for extra steps."""
    # Nodes 1 and 2 are 10 m apart, node 3 far: with 3 extra steps a nearest ant bounces 1-2.
    prob = make_problem([[300, 0], [310, 0], [0, 2000]], [1e5] * 3, 8)
    paths = aciga.ant_paths(prob, np.random.default_rng(20), 300, beta=4.0, heuristic="nearest")
    assert is_valid_population(prob, paths).all()
    bounces = ((paths[:, 1:-2] == 1) & (paths[:, 2:-1] == 2)) | ((paths[:, 1:-2] == 2) & (paths[:, 2:-1] == 1))
    assert (bounces.sum(axis=1) >= 3).mean() > 0.8
    with pytest.raises(ValueError):
        aciga.ant_paths(prob, np.random.default_rng(0), 3, heuristic="psychic")


def test_ant_paths_with_pheromone_matrix_follow_the_trail():
    """A strong trail towards node 2 from the base makes ants start there (α active with a matrix)."""
    prob = make_problem([[100, 0], [120, 10], [0, 300]], [1e4] * 3, 6)
    tau = np.ones((4, 4))
    tau[0, 2] = 1e4
    first = aciga.ant_paths(prob, np.random.default_rng(3), 500, pheromone=tau, alpha=1.0)[:, 1]
    assert (first == 2).mean() > 0.95


# --------------------------------------------------------------------------- mutations


def test_flip_swap_slide_index_semantics():
    """flip reverses i..j, swap exchanges i and j, slide rotates i..j left by one (paper Fig. 4)."""
    idx = np.arange(8)[None, :]
    path = np.array([0, 1, 2, 3, 4, 5, 6, 0])
    assert path[aciga._flip_src(idx, 2, 5)[0]].tolist() == [0, 1, 5, 4, 3, 2, 6, 0]
    assert path[aciga._swap_src(idx, 2, 5)[0]].tolist() == [0, 1, 5, 3, 4, 2, 6, 0]
    assert path[aciga._slide_src(idx, 2, 5)[0]].tolist() == [0, 1, 3, 4, 5, 2, 6, 0]


@pytest.mark.parametrize("op", ["flip", "swap", "slide"])
def test_reorder_keeps_base_multiset_and_validity(p15_problem, op):
    """Reordering mutations never move the base, keep the visits' multiset and never yield equal neighbours."""
    rng = np.random.default_rng(4)
    t0 = aciga.ant_paths(p15_problem, rng, 400)
    kids = aciga.reorder(t0, rng, op)
    assert is_valid_population(p15_problem, kids).all()
    assert (kids[:, 0] == 0).all() and (kids[:, -1] == 0).all()
    assert (np.sort(kids, axis=1) == np.sort(t0, axis=1)).all()
    assert (kids != t0).any(axis=1).mean() > 0.5


def test_reorder_discards_to_parent_when_no_valid_offspring_exists():
    """A path whose every reordering puts a node twice in a row comes back as an unchanged copy."""
    prob = make_problem([[100, 0], [0, 100]], [1e4, 1e4], 7)
    t0 = np.array([[0, 1, 2, 1, 2, 1, 0]] * 20)
    # The multiset {1,1,1,2,2} has one valid order, 1 2 1 2 1: every offspring is the parent.
    for op in ("flip", "swap", "slide"):
        kids = aciga.reorder(t0, np.random.default_rng(5), op)
        assert is_valid_population(prob, kids).all()
        assert (kids == t0).all()


def test_reassign_changes_which_nodes_repeat_and_stays_valid(p15_problem):
    """reassign moves one repeated visit to another node: valid, and the visit multiset changes."""
    rng = np.random.default_rng(6)
    t0 = aciga.ant_paths(p15_problem, rng, 400)
    kids, changed = aciga.reassign(t0, rng, p15_problem.m)
    assert is_valid_population(p15_problem, kids).all()
    assert changed.all()  # K = 22 > m + 2: every path has a repeated node
    diff = (np.sort(kids, axis=1) != np.sort(t0, axis=1)).any(axis=1)
    assert diff[changed].all()
    assert ((kids != t0).sum(axis=1) == 1).all()


def test_reassign_is_a_noop_without_repeated_visits():
    """With K = m + 2 there is nothing to reassign; the paths come back unchanged."""
    prob = random_problem(7, 6, 0)
    t0 = aciga.ant_paths(prob, np.random.default_rng(7), 50)
    kids, changed = aciga.reassign(t0, np.random.default_rng(8), prob.m)
    assert not changed.any() and (kids == t0).all()


def test_reinsert_changes_the_visits_and_stays_valid(p15_problem):
    """reinsert deletes a repeated visit and inserts a node elsewhere: valid, multiset changed."""
    rng = np.random.default_rng(15)
    t0 = aciga.ant_paths(p15_problem, rng, 400)
    for leg in (None, aciga.leg_times(p15_problem)):
        kids, changed = aciga.reinsert(t0, rng, p15_problem.m, leg)
        assert is_valid_population(p15_problem, kids).all()
        assert changed.mean() > 0.9
        assert (kids[~changed] == t0[~changed]).all()
        assert (kids[changed] != t0[changed]).any(axis=1).all()


def test_guided_reassign_picks_one_of_the_nearest_nodes():
    """With leg times, reassign gives the step one of the GUIDE_NODES nodes with the least detour."""
    # In 0 3 4 5 6 1 2 1 0 node 1 repeats (steps 5 and 7). At step 7 (between node 2 and the
    # base) the admissible nodes are 3..6; node 5 has the longest detour, so the three nearest
    # are 3, 4 and 6 and node 5 must never be chosen there (a uniform pick would choose it 1/4).
    pos = [[100, 0], [110, 10], [5000, 0], [0, 5000], [-5000, 0], [0, -5000]]
    prob = make_problem(pos, [1e5] * 6, 9)
    t0 = np.array([[0, 3, 4, 5, 6, 1, 2, 1, 0]] * 400)
    kids, changed = aciga.reassign(t0, np.random.default_rng(16), prob.m, aciga.leg_times(prob))
    assert is_valid_population(prob, kids).all() and changed.all()
    at7 = kids[kids[:, 7] != 1, 7]
    assert len(at7) > 100
    assert set(at7.tolist()) == {3, 4, 6}
    unguided, _ = aciga.reassign(t0, np.random.default_rng(16), prob.m)
    assert 5 in set(unguided[unguided[:, 7] != 1, 7].tolist())


def test_islands_give_one_valid_elite_each(p15_problem):
    """genetic_search with 4 islands returns 4 valid elites, the best among them no worse than reported."""
    rng = np.random.default_rng(17)
    pop = aciga.ant_paths(p15_problem, rng, 80)
    best, best_cost, hist, elites = aciga.genetic_search(p15_problem, rng, pop, 6, "default", islands=4)
    assert elites.shape == (4, 22) and is_valid_population(p15_problem, elites).all()
    assert evaluate_population(p15_problem, elites).cost.min() >= best_cost - 1e-12
    assert len(hist) == 6


def test_paper_operators_never_change_the_multiset_of_visits(p15_problem):
    """operators='paper' only reorders: the answer's visits are those of some initial ant path."""
    seed, pop_size = 18, 40
    initial = aciga.ant_paths(p15_problem, np.random.default_rng(seed), pop_size)
    sol = aciga.solve(p15_problem, np.random.default_rng(seed), pop_size=pop_size, generations=15, operators="paper")
    multisets = {tuple(r) for r in np.sort(initial, axis=1)}
    assert tuple(np.sort(sol.path)) in multisets


def test_polish_never_worsens_the_best(p15_problem):
    """polish returns a path no worse than the GA's best, within its row budget."""
    rng = np.random.default_rng(19)
    pop = aciga.ant_paths(p15_problem, rng, 40)
    best, best_cost, _, elites = aciga.genetic_search(p15_problem, rng, pop, 3, "default", islands=2)
    p, c = aciga.polish(p15_problem, elites, best, best_cost, 5000)
    check_path(p15_problem, p)
    assert c <= best_cost
    assert c == pytest.approx(float(evaluate_population(p15_problem, p[None, :]).cost[0]))


# --------------------------------------------------------------------------- GA and solve


def test_history_is_non_increasing_and_one_entry_per_generation(p15_problem):
    """The best so far is kept: the per-generation best cost never rises."""
    sol = aciga.solve(p15_problem, np.random.default_rng(9), pop_size=80, generations=15, operators="paper")
    h = np.array(sol.history)
    assert len(h) == 15
    assert (np.diff(h) <= 0).all()
    assert np.isclose(h[-1], evaluate_population(p15_problem, sol.path[None, :]).cost[0])


def test_same_seed_same_path_bit_for_bit(p15_problem):
    """Two runs with the same seed return identical paths and histories; another seed may differ."""
    a = aciga.solve(p15_problem, np.random.default_rng(11), pop_size=60, generations=10)
    b = aciga.solve(p15_problem, np.random.default_rng(11), pop_size=60, generations=10)
    assert a.path.tobytes() == b.path.tobytes()
    assert a.history == b.history
    assert a.eval == b.eval


def test_solve_finds_the_spec_worked_example_optimum(tiny_problem):
    """On tiny.toml (docs/MODEL.md §6) ACIGA returns row 1, 0 1 2 3 1 0 with J = 0.934578."""
    sol = aciga.solve(tiny_problem, np.random.default_rng(0), pop_size=40, generations=20)
    assert sol.path.tolist() == [0, 1, 2, 3, 1, 0]
    assert sol.eval.objective == pytest.approx(0.934578, abs=1e-6)


def test_paper_operators_find_the_spec_optimum_too(tiny_problem):
    """operators='paper' (no reassign, no local search) also solves the worked example."""
    sol = aciga.solve(tiny_problem, np.random.default_rng(1), pop_size=100, generations=30, operators="paper")
    assert sol.algorithm == "aciga-paper"
    assert sol.eval.objective == pytest.approx(0.934578, abs=1e-6)


def test_local_search_never_worsens_and_reaches_a_local_optimum(p15_problem):
    """local_search returns a path no worse than its start, and a second pass finds nothing."""
    rng = np.random.default_rng(12)
    start = aciga.ant_paths(p15_problem, rng, 1)[0]
    c0 = float(evaluate_population(p15_problem, start[None, :]).cost[0])
    path, c, used = aciga.local_search(p15_problem, start, c0, max_rounds=200, wide_nodes=4)
    assert c < c0 and used > 0
    check_path(p15_problem, path)
    path2, c2, _ = aciga.local_search(p15_problem, path, c, max_rounds=5, wide_nodes=4)
    assert c2 == c and (path2 == path).all()


def test_local_search_respects_its_row_budget(p15_problem):
    """local_search never evaluates more rows than its budget (0 rows: returns the start)."""
    start = aciga.ant_paths(p15_problem, np.random.default_rng(12), 1)[0]
    c0 = float(evaluate_population(p15_problem, start[None, :]).cost[0])
    path, c, used = aciga.local_search(p15_problem, start, c0, budget_rows=0)
    assert used == 0 and c == c0 and (path == start).all()
    _, _, used = aciga.local_search(p15_problem, start, c0, budget_rows=3000, wide_nodes=4)
    assert 0 < used <= 3000


def test_flight_time_objective_is_gamma1_s_plus_gamma2_w(p15_problem):
    """With objective 'flight-time' the returned objective is γ1 S + γ2 W (no difficulty term)."""
    prob = RouteProblem.from_scenario(load_scenario(MISSIONS / "paper-15.toml"), steps=17, objective="flight-time")
    sol = aciga.solve(prob, np.random.default_rng(13), pop_size=80, generations=10)
    ev = sol.eval
    assert ev.objective == pytest.approx(prob.gamma1 * ev.flight_time_s + prob.gamma2 * ev.overdue_penalty)


def test_progress_is_called_once_per_generation(tiny_problem):
    """progress(done, total) reports every generation, ending at total."""
    calls = []
    aciga.solve(tiny_problem, np.random.default_rng(0), pop_size=8, generations=7, progress=lambda d, t: calls.append((d, t)))
    assert calls == [(g, 7) for g in range(1, 8)]


def test_solve_params_reads_planner_params(tiny_problem):
    """solve_params takes pop_size, generations and operators from PlannerParams."""
    sol = aciga.solve_params(tiny_problem, np.random.default_rng(0), PlannerParams(pop_size=8, generations=5, operators="paper"))
    assert len(sol.history) == 5 and sol.algorithm == "aciga-paper"


def test_one_node_problems():
    """One node: K = 3 gives base-node-base; K > 3 has no valid path and is a RouteError."""
    sol = aciga.solve(make_problem([[100, 0]], [1000], 3), np.random.default_rng(0), pop_size=4, generations=2)
    assert sol.path.tolist() == [0, 1, 0]
    with pytest.raises(RouteError, match="one node"):
        aciga.solve(make_problem([[100, 0]], [1000], 5), np.random.default_rng(0), pop_size=4, generations=2)


def test_bad_arguments_are_rejected(tiny_problem):
    """Unknown keywords, a too-small population and unknown operators raise."""
    rng = np.random.default_rng(0)
    with pytest.raises(TypeError):
        aciga.solve(tiny_problem, rng, pop_size=8, generations=1, nonsense=1)
    with pytest.raises(ValueError):
        aciga.solve(tiny_problem, rng, pop_size=3, generations=1)
    with pytest.raises(ValueError):
        aciga.solve(tiny_problem, rng, pop_size=8, generations=1, operators="fancy")


def test_population_not_a_multiple_of_four_still_valid(p15_problem):
    """pop_size 10 (two groups and two carried over) still returns a valid path."""
    sol = aciga.solve(p15_problem, np.random.default_rng(14), pop_size=10, generations=5)
    assert_valid_solution(p15_problem, sol)


# --------------------------------------------------------------------------- properties


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    inst=st.integers(0, 10_000),
    m=st.integers(1, 6),
    extra=st.integers(0, 4),
    seed=st.integers(0, 2**32 - 1),
    objective=st.sampled_from(["full", "flight-time"]),
)
def test_every_solver_returns_a_valid_path(inst, m, extra, seed, objective):
    """Property: on random small instances every planner returns a valid, correctly evaluated path."""
    if m == 1:
        extra = 0
    prob = random_problem(inst, m, extra, objective)
    sols = [
        aciga.solve(prob, np.random.default_rng(seed), pop_size=12, generations=4),
        aciga.solve(prob, np.random.default_rng(seed), pop_size=12, generations=4, operators="paper"),
        baselines.solve_ga(prob, np.random.default_rng(seed), pop_size=12, generations=4),
        baselines.solve_ga(prob, np.random.default_rng(seed), pop_size=12, generations=4, operators="default"),
        baselines.solve_oaco(prob, np.random.default_rng(seed), ants=8, iterations=3),
    ]
    if baselines.count_valid_sequences(m, prob.steps) <= 20_000:
        exact = baselines.solve_exact(prob)
        sols.append(exact)
        for s in sols:
            assert evaluate_population(prob, s.path[None, :]).cost[0] >= exact.history[-1] - 1e-9
    for s in sols:
        assert_valid_solution(prob, s)


@pytest.mark.parametrize("model", ["copter", "px4"])
def test_solvers_work_with_turn_dependent_timing(tmp_path, model):
    """With a timing model whose legs depend on turns, every planner returns a valid, correctly evaluated path."""
    text = (MISSIONS / "paper-15.toml").read_text().replace('timing = "paper"', f'timing = "{model}"')
    f = tmp_path / "p15.toml"
    f.write_text(text)
    scen = load_scenario(f)
    prob = RouteProblem.from_scenario(scen, node_ids=[1, 2, 3, 4, 5], steps=9)
    exact = baselines.solve_exact(prob)
    for sol in (
        aciga.solve(prob, np.random.default_rng(0), pop_size=60, generations=15),
        baselines.solve_ga(prob, np.random.default_rng(0), pop_size=20, generations=5),
        baselines.solve_oaco(prob, np.random.default_rng(0), ants=10, iterations=3),
        exact,
    ):
        assert_valid_solution(prob, sol)
        assert sol.history[-1] >= exact.history[-1] - 1e-9
