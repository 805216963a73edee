"""The frame solver at scale (issue 19): windows and clusters, the local re-solve, the event cap,
and ``simulate(engine="solver")``, each held to the exact engine frame by frame.
"""
import numpy as np
import pytest
import torch

from pignn.data.lattice import lattice_scene
from pignn.physics import frame_solver as fs
from pignn.physics import neighbours as nb
from pignn.physics import simulate
from pignn.physics.exact import EventLimitError, rollout
from pignn.physics.scene import Scene

from .test_frame_solver import ROUND_OFF, _batch


@pytest.fixture(autouse=True)
def torch_frame_solver(monkeypatch):
    """These tests hold the torch frame solver itself: ``simulate(engine="solver")`` runs it, not the
    compiled path (which ``test_compiled_loop.py`` holds to it)."""
    from pignn.physics import solver_engine

    monkeypatch.setattr(solver_engine, "COMPILED", False)


def _one_frame(scene, response=None, **kw):
    return fs.resolve_frame(*_batch([scene], [(scene.positions, scene.velocities)]), 0.1, 1, response=response, **kw)


def _agrees_with_exact(scene, out):
    truth = rollout(scene, 1)
    np.testing.assert_allclose(out.vel.numpy(), truth.velocities[1], atol=ROUND_OFF, rtol=0)
    np.testing.assert_allclose(out.pos.numpy(), truth.positions[1], atol=ROUND_OFF, rtol=0)


def test_a_crowded_500_disk_box_matches_the_exact_engine_frame_by_frame():
    """Issue 19's crowded scene: r U[0.2, 0.4], m U[0.5, 5], v N(0, 1), packing 0.3, in the box that
    encloses it; the solver engine's every frame, started from the exact state, ends on the exact one."""
    scene = lattice_scene(500, 0.3, np.random.default_rng(5), radius=(0.2, 0.4), velocity_sigma=1.0, boxed=True)
    assert scene.n > fs.SPLIT_MIN_BODIES  # the windows-and-clusters path
    truth = rollout(scene, 10)
    worst, events = 0.0, 0
    for k in range(10):
        state = scene.with_state_unchecked(truth.positions[k], truth.velocities[k])
        (traj,) = simulate([state], steps=1, engine="solver")
        worst = max(worst, np.abs(traj.positions[1] - truth.positions[k + 1]).max(),
                    np.abs(traj.velocities[1] - truth.velocities[k + 1]).max())
        events += traj.collisions
    assert worst < ROUND_OFF
    assert events == truth.collisions + truth.wall_collisions > 500  # a crowded frame: ~100 contacts


def test_the_solver_engine_rolls_a_batch_out_like_the_exact_engine():
    scenes = [lattice_scene(n, 0.2, np.random.default_rng(n), (0.3, 0.5), velocity_sigma=1.0, boxed=n == 30) for n in (5, 30, 80)]
    for traj, scene in zip(simulate(scenes, steps=20, engine="solver"), scenes):
        truth = rollout(scene, 20)
        assert traj.positions.shape == truth.positions.shape
        np.testing.assert_allclose(traj.positions, truth.positions, atol=1e-7, rtol=0)  # 20 frames of chaos


def test_a_bad_engine_name_is_refused():
    scene = Scene([[0.0, 0.0]], [[1.0, 0.0]], [1.0], [0.5])
    with pytest.raises(ValueError) as err:
        simulate(scene, engine="solvr")
    assert str(err.value) == "engine must be one of exact, solver, pymunk, pymunk_naive, got 'solvr'"


def test_the_independent_contact_rule_on_a_case_built_to_break_it(monkeypatch):
    """A–B at t = 0.01 and C–D at t = 0.06 are each body's earliest and share no body, so they look
    independent; but B, kicked by A, reaches C at t = 0.03, before C meets D. Firing C–D with A–B
    would be wrong: the solver must take B–C first, as the exact engine does."""
    monkeypatch.setattr(fs, "SPLIT_MIN_BODIES", 0)  # the windows-and-clusters path for four disks
    scene = Scene([[0.0, 0.0], [0.65, 0.0], [1.35, 0.0], [1.35, 0.9]],
                  [[5.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, -5.0]], [1.0] * 4, [0.3] * 4)
    out = _one_frame(scene)
    _agrees_with_exact(scene, out)
    pairs = out.pairs.T.tolist()
    assert pairs == [[0, 1], [1, 2], [2, 3]]
    assert abs(float(out.pair_time[1]) - 0.03) < 1e-12  # B–C first
    assert float(out.pair_time[2]) - 0.06 > 1e-3  # then C, moving away, meets D later, obliquely


def test_independent_contacts_reach_the_response_in_one_call(monkeypatch):
    """Two pairs far apart touch at t = 0.01 and t = 0.05: one loop iteration, one response call."""
    monkeypatch.setattr(fs, "SPLIT_MIN_BODIES", 0)
    scene = Scene([[0.0, 0.0], [0.65, 0.0], [10.0, 0.0], [10.85, 0.0]],
                  [[5.0, 0.0], [0.0, 0.0], [5.0, 0.0], [0.0, 0.0]], [1.0, 2.0, 1.0, 3.0], [0.3] * 4)
    calls = []

    def spy(c):
        calls.append(c.second.tolist())
        return fs.eq4_response(c)

    out = _one_frame(scene, response=spy)
    _agrees_with_exact(scene, out)
    assert calls == [[1, 3]]


def test_the_re_solve_is_local():
    """The heavy-to-light chain of test_frame_solver (the last disk leaves at ~8× the top speed and
    reaches a disk out of first reach) inside a 400-disk sparse scene: only its cluster is solved again."""
    rng = np.random.default_rng(1)
    crowd = lattice_scene(400, 0.05, rng, radius=(0.2, 0.4), velocity_sigma=0.3)
    chain_p = np.array([[0.0, 0.0], [0.41, 0.0], [0.82, 0.0], [1.23, 0.0], [3.13, 0.0]]) + [-10.0, -10.0]
    chain_v = np.array([[3.0, 0.0]] + [[0.0, 0.0]] * 4)
    scene = Scene(np.r_[crowd.positions, chain_p], np.r_[crowd.velocities, chain_v],
                  np.r_[crowd.masses, [1000.0, 10.0, 0.1, 0.001, 1.0]], np.r_[crowd.radii, [0.2] * 5])
    solved = []
    original = fs._Frame._solve_units

    def spy(self, p, v, spin, t0, span, over, units):
        window, mask = original(self, p, v, spin, t0, span, over, units)
        solved.append((over is not None, int(mask.sum())))
        return window, mask

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(fs._Frame, "_solve_units", spy)
        out = _one_frame(scene)
    _agrees_with_exact(scene, out)
    assert out.re_solved.tolist() == [True]
    redone = [n for again, n in solved if again]
    assert redone and max(redone) <= 5  # the chain's five disks, not the scene's 405


def test_an_overrun_that_links_nothing_new_is_not_solved_again():
    """A heavy disk hits a light one far from the crowd: the light one leaves at ~2× the heavy one's
    speed, past its bound, but its raised bound links no new pair (the pair that kicked it was
    linked already), so the window stands as solved, and agrees with the exact engine."""
    rng = np.random.default_rng(1)
    crowd = lattice_scene(400, 0.05, rng, radius=(0.2, 0.4), velocity_sigma=0.3)
    pair_p = np.array([[0.0, 0.0], [0.41, 0.0]]) + [1000.0, 1000.0]
    pair_v = np.array([[3.0, 0.0], [0.0, 0.0]])
    scene = Scene(np.r_[crowd.positions, pair_p], np.r_[crowd.velocities, pair_v],
                  np.r_[crowd.masses, [1000.0, 0.001]], np.r_[crowd.radii, [0.2] * 2])
    verdicts = []
    original = fs._links_nothing_new

    def spy(solved, raised):
        verdicts.append(original(solved, raised))
        return verdicts[-1]

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(fs, "_links_nothing_new", spy)
        out = _one_frame(scene)
    _agrees_with_exact(scene, out)
    assert verdicts == [True]  # one overrun, and nothing new within its reach
    assert out.re_solved.tolist() == [False]
    assert float(out.vel[-1].norm()) > 5.0  # the last disk leaves well past 2 × the scene's rms speed


def test_the_event_cap_raises_for_the_engine_naming_scene_and_frame(monkeypatch):
    chain = Scene([[0.0, 0.0], [1.05, 0.0], [2.1, 0.0]], [[4.0, 0.0], [0.0, 0.0], [0.0, 0.0]],
                  [1.0, 1.0, 1.0], [0.5, 0.5, 0.5], source="chain.json")
    free = Scene([[0.0, 0.0]], [[1.0, 0.0]], [1.0], [0.5])
    monkeypatch.setattr(fs, "MAX_EVENTS_PER_FRAME", 1)
    with pytest.raises(EventLimitError) as err:
        simulate([free, chain], steps=3, engine="solver")
    assert str(err.value) == ("frame solver: scene 1 (chain.json), frame 1: more than 1 event iterations "
                              "in one window of the frame")


def test_the_event_cap_warns_a_prior_once_with_the_count(monkeypatch):
    chain = Scene([[0.0, 0.0], [1.05, 0.0], [2.1, 0.0]], [[4.0, 0.0], [0.0, 0.0], [0.0, 0.0]],
                  [1.0, 1.0, 1.0], [0.5, 0.5, 0.5])
    monkeypatch.setattr(fs, "MAX_EVENTS_PER_FRAME", 1)
    args = _batch([chain, chain], [(chain.positions, chain.velocities)] * 2)
    with pytest.warns(RuntimeWarning) as seen:
        out = fs.resolve_frame(*args, 0.1, 2)
    assert [str(w.message) for w in seen] == ["frame solver: 2 of 2 scenes hit MAX_EVENTS_PER_FRAME = 1 in this "
                                              "frame; the rest of their window was ballistic"]
    assert out.capped.tolist() == [True, True]
    with pytest.raises(ValueError, match="on_cap must be one of warn, raise, flag, got 'skip'"):
        fs.resolve_frame(*args, 0.1, 2, on_cap="skip")


def test_clusters_on_the_cpu_and_in_torch_agree():
    """SciPy's components (the CPU path) and the torch label propagation (other devices) give the
    same partition of a random sparse graph, with chains long enough to need several passes."""
    from pignn.physics.neighbours import _clusters_torch, clusters

    rng = np.random.default_rng(3)
    n = 2000
    i = rng.integers(0, n, 1500)
    pairs = torch.tensor(np.stack([i, np.minimum(i + rng.integers(1, 4, 1500), n - 1)]))
    a, b = clusters(n, pairs).numpy(), _clusters_torch(n, pairs).numpy()
    # the same partition: body k's label maps one-to-one between the two
    assert len(set(zip(a.tolist(), b.tolist()))) == len(np.unique(a)) == len(np.unique(b)) < n // 2
    assert (a[pairs[0]] == a[pairs[1]]).all() and (b[pairs[0].numpy()] == b[pairs[1].numpy()]).all()


def test_a_few_links_are_clustered_in_python_as_scipy_would():
    """Up to FEW_LINKS pairs, ``clusters`` walks them in Python (union–find): the same partition as
    SciPy's, each component labelled by a body of it, on random graphs with chains and cycles."""
    from pignn.physics import neighbours as nb

    rng = np.random.default_rng(4)
    for _ in range(300):
        n, links = int(rng.integers(2, 300)), int(rng.integers(0, nb.FEW_LINKS + 1))
        i, j = rng.integers(0, n, links), rng.integers(0, n, links)
        keep = i != j
        pairs = torch.tensor(np.stack([np.minimum(i, j)[keep], np.maximum(i, j)[keep]])).reshape(2, -1)
        few = nb.clusters(n, pairs).numpy()
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(nb, "FEW_LINKS", -1)  # force SciPy
            ref = nb.clusters(n, pairs).numpy()
        assert len(set(zip(few.tolist(), ref.tolist()))) == len(np.unique(few)) == len(np.unique(ref))
        assert (few[few] == few).all()  # each label is a body of its own component


def test_gradcheck_through_windows_clusters_and_a_re_solve(monkeypatch):
    """The big-scene path keeps the gradient: the chain of test_frame_solver_grad with a wall, cut
    into windows and clusters, and a body kicked past its speed bound (so a cluster is re-solved)."""
    monkeypatch.setattr(fs, "SPLIT_MIN_BODIES", 0)
    # the chain's last disk, kicked past its bound, reaches disk 3 (out of its first reach), which then hits a wall
    pos = torch.tensor([[0.0, 0.0], [0.62, 0.03], [1.25, -0.02], [2.2, 0.0]], dtype=torch.float64)
    vel = torch.tensor([[3.0, 0.2], [0.0, 0.0], [0.0, 0.1], [2.0, -1.0]], dtype=torch.float64)
    radius = torch.full((4,), 0.3, dtype=torch.float64)
    box = torch.tensor([[-5.0, -5.0, 2.7, 5.0]], dtype=torch.float64)
    batch = torch.zeros(4, dtype=torch.long)

    def f(p, v, log_m, e):
        out = fs.resolve_frame(p, v, log_m.exp(), radius, e.expand(4), batch, box, 0.1, 1)
        return out.pos, out.vel

    log_m = torch.tensor([2.0, 0.0, -2.0, 0.0], dtype=torch.float64)  # heavy → light → lighter: speeds grow
    e = torch.tensor(0.8, dtype=torch.float64)
    out = fs.resolve_frame(pos, vel, log_m.exp(), radius, e.expand(4), batch, box, 0.1, 1)
    assert out.re_solved.tolist() == [True] and len(out.wall_body) == 1 and out.pairs.shape[1] == 3
    inputs = (pos.requires_grad_(), vel.requires_grad_(), log_m.requires_grad_(), e.requires_grad_())
    assert torch.autograd.gradcheck(f, inputs, eps=1e-7, atol=1e-6)


def test_a_raised_bodys_pairs_merge_into_the_frames_in_order():
    """``_merged_keys`` (the re-solve's candidate update) is the sorted union, with no repeats."""
    rng = np.random.default_rng(2)
    for _ in range(500):
        a = np.unique(rng.integers(0, 200, rng.integers(0, 60)))
        b = np.unique(rng.integers(0, 200, rng.integers(0, 10)))
        out = fs._merged_keys(torch.tensor(a, dtype=torch.long), torch.tensor(b, dtype=torch.long))
        np.testing.assert_array_equal(out.numpy(), np.union1d(a, b))


def _counted_trees(monkeypatch) -> list:
    """A list that gets one entry for every k-d tree built from now on."""
    builds, original = [], nb.BodyTree.__init__

    def counting(self, *args, **kw):
        builds.append(1)
        original(self, *args, **kw)

    monkeypatch.setattr(nb.BodyTree, "__init__", counting)
    return builds


def _fresh_tree_every_frame(scene, frames):
    """The solver engine's rollout with no list kept: a new k-d tree for every frame."""
    (pos, vel, mass, radius, restitution, batch, box), out = _batch([scene], [(scene.positions, scene.velocities)]), []
    with torch.inference_mode():
        for _ in range(frames):
            ev = fs.resolve_frame(pos, vel, mass, radius, restitution, batch, box, 0.1, 1, on_cap="raise")
            pos, vel = ev.pos, ev.vel
            out.append(pos.numpy().copy())
    return np.stack(out)


def test_a_kept_neighbour_list_rolls_out_bit_for_bit_as_a_tree_a_frame(monkeypatch):
    """The solver engine keeps a big scene's candidate pairs from frame to frame (a Verlet list with
    a skin): the tree is queried every few frames, re-solves query it with the drift added, and the
    rollout is the one a fresh tree every frame gives, bit for bit."""
    scene = lattice_scene(500, 0.3, np.random.default_rng(5), radius=(0.2, 0.4), velocity_sigma=1.0, boxed=True)
    builds, drifted_queries = _counted_trees(monkeypatch), []
    original_partners = nb.BodyTree.partners

    def spying_partners(self, bodies, points, reach):
        drifted_queries.append(1)
        return original_partners(self, bodies, points, reach)

    monkeypatch.setattr(nb.BodyTree, "partners", spying_partners)
    monkeypatch.setattr(nb, "LIST_PAIRS", float("inf"))  # keep the full skin in this crowded box
    (kept,) = simulate([scene], steps=10, engine="solver")
    kept_builds, kept_queries = len(builds), len(drifted_queries)
    builds.clear()
    fresh = _fresh_tree_every_frame(scene, 10)
    assert len(builds) == 10 and kept_builds <= 5  # one tree a frame against one every two or more
    assert kept_queries > 0  # some re-solve asked a tree built frames before for an overrun body's partners
    np.testing.assert_array_equal(kept.positions[1:], fresh)


def test_a_neighbour_list_holds_every_pair_its_drift_can_bring_within_reach():
    """Pairs within ``reach`` after the bodies drift are all in the list while reach + 2 × drift stays
    within the listed reach; past it the list is built again, at the new positions."""
    rng = np.random.default_rng(3)
    batch = torch.zeros(400, dtype=torch.long)
    pos = torch.as_tensor(rng.uniform(0, 20, (400, 2)))
    within = lambda p, reach: {(i, j) for i, j in (torch.cdist(p, p) <= reach).nonzero().tolist() if i < j}
    listed = nb.NeighbourList()
    first, drift = listed.pairs(pos, batch, 1.0, skin=0.5)
    assert drift == 0.0 and set(map(tuple, first.T.tolist())) == within(pos, 1.5)
    for step in (0.1, 0.2):  # drift 0.1 and 0.2: 1.0 + 2 × drift ≤ 1.5, the list stands
        moved = pos + torch.as_tensor(rng.normal(size=(400, 2)))
        moved = pos + (moved - pos) / (moved - pos).norm(dim=1, keepdim=True) * step
        again, drift = listed.pairs(moved, batch, 1.0, skin=0.5)
        assert again is first and drift == pytest.approx(step)
        assert within(moved, 1.0) <= set(map(tuple, again.T.tolist()))
    far = pos.clone()
    far[7] += 0.3  # 1.0 + 2 × 0.3 > 1.5: rebuilt around the new positions
    rebuilt, drift = listed.pairs(far, batch, 1.0, skin=0.5)
    assert drift == 0.0 and set(map(tuple, rebuilt.T.tolist())) == within(far, 1.5)


def test_a_re_solve_asks_an_old_tree_for_partners_with_the_drift_added():
    """An overrun body's partners come from a tree built frames before: a partner that has drifted
    0.3 m closer since is found, as a tree built now finds it (without the drift it is missed: the
    partner here is the scene's fastest and largest, so the query has no other slack)."""
    rng = np.random.default_rng(2)
    crowd = lattice_scene(100, 0.05, rng, radius=(0.2, 0.3), velocity_sigma=0.3)
    a, b = crowd.n, crowd.n + 1
    far = crowd.positions + [100.0, 0.0]
    distance = 0.2 + 0.4 + (20.0 + 30.0) * 0.1 - 0.01  # r_a + r_b + (bound_a + bound_b) dt, just inside
    now = np.r_[far, [[0.0, 0.0], [distance, 0.0]]]
    then = np.r_[far, [[0.0, 0.0], [distance + 0.3, 0.0]]]
    scene = Scene(now, np.r_[crowd.velocities, [[0.0, 0.0], [0.0, 0.0]]], np.r_[crowd.masses, [1.0, 1.0]],
                  np.r_[crowd.radii, [0.2, 0.4]])
    pos, vel, mass, radius, restitution, batch, _ = _batch([scene], [(scene.positions, scene.velocities)])
    old = nb.NeighbourList()
    old.pairs(torch.as_tensor(then), batch, 2.0, skin=5.0)
    found = []
    for listed in (old, nb.NeighbourList()):
        frame = fs._Frame(pos, vel, mass, radius, restitution, batch, None, 0.1, 1, fs.eq4_response, listed)
        frame.bound = frame.bound.clone()
        frame.bound[a], frame.bound[b] = 20.0, 30.0  # a overran; b is the top speed
        found.append(frame._candidates(pos, 0.0, torch.tensor([a])))
        assert frame.drift == pytest.approx(0.3 if listed is old else 0.0)
    assert [a, b] in found[0].T.tolist()
    assert torch.equal(found[0], found[1])


def test_spans_refused_by_their_link_count_are_those_clustering_refuses(monkeypatch):
    """A crowded box: the spans halved for more than CROWDED_LINKS links a body, unclustered, are
    spans whose clusters are too big; the windows, and so the frames, are those clustering alone picks."""
    scene = lattice_scene(500, 0.3, np.random.default_rng(5), radius=(0.2, 0.4), velocity_sigma=1.0, boxed=True)
    original_span, original_clustered = fs._Frame._span, fs._Frame._clustered
    runs = []
    for limit in (fs.CROWDED_LINKS, float("inf")):
        spans, clusterings = [], []

        def span(self, *args):
            ticks, units = original_span(self, *args)
            spans.append(ticks)
            return ticks, units

        def clustered(self, *args):
            clusterings.append(1)
            return original_clustered(self, *args)

        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(fs, "CROWDED_LINKS", limit)
            mp.setattr(fs._Frame, "_span", span)
            mp.setattr(fs._Frame, "_clustered", clustered)
            (traj,) = simulate([scene], steps=5, engine="solver")
        runs.append((spans, len(clusterings), traj))
    (spans, clusterings, traj), (spans_alone, clusterings_alone, traj_alone) = runs
    assert spans == spans_alone and clusterings < clusterings_alone  # the same windows, fewer clusterings
    np.testing.assert_array_equal(traj.positions, traj_alone.positions)


def test_a_crowded_list_shrinks_its_skin_to_about_list_pairs_a_body():
    """A list that came out with more than LIST_PAIRS pairs a body is built next with a skin that
    brings it to about that many (pairs grow as the reach squared)."""
    rng = np.random.default_rng(4)
    batch = torch.zeros(2000, dtype=torch.long)
    pos = torch.as_tensor(rng.uniform(0, 40, (2000, 2)))  # 1.25 bodies a m²
    listed = nb.NeighbourList()
    first, _ = listed.pairs(pos, batch, 1.0, skin=2.0)  # reach 3 m: ~18 pairs a body
    assert first.shape[1] > 2 * nb.LIST_PAIRS * 2000
    far = pos.clone()
    far[0] += 2.0  # drifted past the skin: built again
    again, drift = listed.pairs(far, batch, 1.0, skin=2.0)
    assert drift == 0.0 and 1.0 < listed.reach < 3.0
    assert 0.7 * nb.LIST_PAIRS * 2000 < again.shape[1] < 1.3 * nb.LIST_PAIRS * 2000


def _same_partition(a: torch.Tensor, b: torch.Tensor) -> bool:
    """Two labellings (N,) of the same bodies name the same clusters (up to renaming)."""
    pairs = torch.unique(torch.stack([a, b]), dim=1)
    return len(torch.unique(pairs[0])) == len(torch.unique(pairs[1])) == pairs.shape[1]


def test_a_re_solve_links_and_clusters_from_the_raised_bodies_alone(monkeypatch):
    """At every re-solve of a crowded box, the links, wall bodies and clusters joined from the raised
    bodies' own pairs are those of linking and clustering every candidate again (masses from 0.1 to 10 kg:
    light disks that heavy ones kick past their bounds, so that there are re-solves to check)."""
    scene = lattice_scene(500, 0.3, np.random.default_rng(5), radius=(0.2, 0.4), mass=(0.1, 10.0), velocity_sigma=1.0,
                          boxed=True)
    original = fs._Frame._merged_units
    checked = []

    def checking(self, units, links, walls, own):
        merged = original(self, units, links, walls, own)
        span = checking.span
        again = self._clustered(*self._links(span, self._gaps(checking.p)))
        assert torch.equal(merged[0], again[0]) and torch.equal(merged[1], again[1])
        assert torch.equal(merged[2], again[2]) and _same_partition(merged[3], again[3])
        checked.append(own.shape[1])
        return merged

    original_raised = fs._Frame._raised_links

    def remember(self, p, span, over, units):
        checking.p, checking.span = p, span
        return original_raised(self, p, span, over, units)

    monkeypatch.setattr(fs._Frame, "_raised_links", remember)
    monkeypatch.setattr(fs._Frame, "_merged_units", checking)
    simulate([scene], steps=10, engine="solver")
    assert len(checked) >= 3 and max(checked) > 0  # re-solves that linked new pairs


def test_a_batch_of_a_big_box_and_a_big_free_scene_keeps_its_list_and_matches_the_exact_engine(monkeypatch):
    """One batch, two big scenes: a crowded box and a sparse free scene (NaN box rows for the second,
    which every wall test must read as no wall). The kept list, the local re-links and the windows
    serve both, and each scene's ten frames match the exact engine's."""
    scenes = [lattice_scene(300, 0.3, np.random.default_rng(8), radius=(0.2, 0.4), velocity_sigma=1.0, boxed=True),
              lattice_scene(300, 0.05, np.random.default_rng(9), radius=(0.2, 0.4), velocity_sigma=1.0)]
    builds = _counted_trees(monkeypatch)
    monkeypatch.setattr(nb, "LIST_PAIRS", float("inf"))  # the full skin, so that the list is kept here
    trajs = simulate(scenes, steps=10, engine="solver")
    assert len(builds) < 10
    for traj, scene in zip(trajs, scenes):
        truth = rollout(scene, 10)
        assert truth.collisions > 10
        np.testing.assert_allclose(traj.positions, truth.positions, atol=1e-7, rtol=0)
