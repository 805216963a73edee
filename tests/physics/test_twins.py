"""Each physics fact that has a NumPy and a torch statement, held together here (issue 12 §1).

- contact time: exact.contact_times (the truth), frame_solver.contact_time (the prior's kernel),
  graphs.features.first_contact_time (the gradient-safe feature);
- energy, momentum, penetration: physics.quantities (metrics, tests) and training.losses (batched,
  differentiable);
- the swept-disk test: graphs.builders.contact_graph (the graph without the prior) and
  data.windows.contact_frames (which training windows hold a contact); the windows' wall test is a
  deliberate superset (any speed, not only toward the wall: keeping one quiet window costs nothing).
"""
import numpy as np
import torch

from pignn.data.windows import contact_frames
from pignn.graphs.builders import contact_graph, wall_contacts
from pignn.graphs.features import first_contact_time
from pignn.physics import quantities as q
from pignn.physics.exact import contact_times
from pignn.physics.frame_solver import contact_time
from pignn.training import losses

RNG = np.random.default_rng(12)


def test_three_contact_times_agree():
    dp, dv = RNG.normal(size=(3000, 2)) * 2, RNG.normal(size=(3000, 2)) * 3
    sigma = RNG.uniform(0.2, 2.0, 3000)
    truth = contact_times(dp, dv, sigma)
    solver = contact_time(torch.tensor(dp), torch.tensor(dv), torch.tensor(sigma)).numpy()
    feature = first_contact_time(torch.tensor(dp), torch.tensor(dv), torch.tensor(sigma)).numpy()
    hit = np.isfinite(truth)
    assert 300 < hit.sum() < 2900
    np.testing.assert_allclose(solver[hit], truth[hit], rtol=1e-13)
    np.testing.assert_allclose(feature[hit], truth[hit], rtol=1e-10)
    assert np.isinf(solver[~hit]).all() and np.isinf(feature[~hit & (np.linalg.norm(dp, axis=1) > sigma)]).all()


def test_energy_momentum_penetration_agree():
    n, scenes = 6, 5
    pos = RNG.uniform(0, 4, (scenes, n, 2))
    vel = RNG.normal(size=(scenes, n, 2))
    mass, radius = RNG.uniform(0.5, 5, n), RNG.uniform(0.3, 0.9, n)
    batch = torch.arange(scenes).repeat_interleave(n)
    t = lambda a: torch.tensor(np.asarray(a).reshape(-1, *np.shape(a)[2:]) if np.ndim(a) > 1 else a)
    m_all, r_all = torch.tensor(np.tile(mass, scenes)), torch.tensor(np.tile(radius, scenes))
    np.testing.assert_allclose(losses.kinetic_energy(t(vel), m_all, batch, scenes).numpy(),
                               q.kinetic_energy(vel, mass), rtol=1e-14)
    np.testing.assert_allclose(losses.momentum(t(vel), m_all, batch, scenes).numpy(), q.momentum(vel, mass),
                               rtol=1e-13, atol=1e-13)
    i, j = np.triu_indices(n, 1)
    for s in range(scenes):
        edges = torch.tensor(np.stack([i, j]))
        pen = losses.pair_penetration(torch.tensor(pos[s]), torch.tensor(radius), edges)
        assert float(pen.max()) == np.float64(q.penetration(pos[s], radius)) or \
            abs(float(pen.max()) - float(q.penetration(pos[s], radius))) < 1e-12
    box = (-1.0, -1.0, 3.0, 3.0)
    walls = losses.wall_penetration(t(pos), r_all, torch.tensor([box] * scenes, dtype=torch.float64), batch)
    np.testing.assert_allclose(walls.reshape(scenes, n).amax(1).numpy(), q.wall_penetration(pos, radius, box),
                               rtol=1e-12, atol=1e-15)


def test_windows_flag_every_frame_the_contact_graph_has_an_edge_in():
    n, steps, dt, margin = 5, 30, 0.1, 0.1
    rng = np.random.default_rng(5)
    pos = np.clip(np.cumsum(rng.normal(scale=0.3, size=(n, steps + 1, 2)), axis=1), -1.0, 1.0)
    pos = pos + np.array([1.6, 0.0]) * np.arange(n)[:, None, None]  # a row of disks jiggling into each other
    vel = rng.normal(scale=2.0, size=(n, steps + 1, 2))
    radius = RNG.uniform(0.2, 0.6, n)
    box = np.array([-1.8, -1.8, 8.2, 1.8])
    flags = contact_frames(pos, vel, radius, dt, margin, box)
    batch = torch.zeros(n, dtype=torch.long)
    graph_frames, wall_frames = [], []
    for k in range(steps + 1):
        p, v, r = torch.tensor(pos[:, k]), torch.tensor(vel[:, k]), torch.tensor(radius)
        graph_frames.append(contact_graph(p, v, r, batch, dt, margin).shape[1] > 0)
        wall_frames.append(len(wall_contacts(p, v, r, batch, torch.tensor(box)[None], dt, margin)[0]) > 0)
    graph_frames, wall_frames = np.array(graph_frames), np.array(wall_frames)
    assert graph_frames.any() and wall_frames.any()
    assert not (graph_frames & ~flags).any()  # the same swept-disk test: every graph frame is flagged
    assert not (wall_frames & ~flags).any()  # and the windows' wall test is a superset
    pairs_only = contact_frames(pos, vel, radius, dt, margin, None)
    np.testing.assert_array_equal(pairs_only, graph_frames)
