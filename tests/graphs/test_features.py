"""The pair frame: contact times, normals, ghosts, invariance of the features."""
import math

import torch

from pignn.graphs.features import edge_features, make_ghosts, node_features, pair_frame

DT = 0.1
f64 = dict(dtype=torch.float64)


def test_head_on_pair_contact_time_and_normal():
    # gap 0.1 m closing at 2 m/s: contact at t = 0.05 s, normal along +x from 0 to 1
    pos = torch.tensor([[0.0, 0.0], [1.1, 0.0]], **f64)
    vel = torch.tensor([[1.0, 0.0], [-1.0, 0.0]], **f64)
    rad = torch.tensor([0.5, 0.5], **f64)
    fr = pair_frame(pos, vel, rad, torch.tensor([0]), torch.tensor([1]), DT)
    assert math.isclose(float(fr.t_star), 0.05, abs_tol=1e-12)
    assert torch.allclose(fr.n, torch.tensor([[1.0, 0.0]], **f64))
    assert abs(float(fr.gap_star)) < 1e-12 and float(fr.dvn) == -2.0


def test_missing_pair_uses_closest_approach_clipped():
    pos = torch.tensor([[0.0, 0.0], [3.0, 0.0]], **f64)
    vel = torch.tensor([[0.0, 0.0], [-1.0, 0.0]], **f64)  # closest approach far beyond dt
    rad = torch.tensor([0.5, 0.5], **f64)
    fr = pair_frame(pos, vel, rad, torch.tensor([0]), torch.tensor([1]), DT)
    assert math.isclose(float(fr.t_star), DT) and math.isclose(float(fr.gap_star), 3.0 - DT - 1.0)


def test_ghost_contact_time_is_wall_contact_time():
    # body at x = 0.7 (r = 0.5) moving at -1 m/s towards the wall x = 0: gap 0.2 m, contact at 0.2 s
    pos = torch.tensor([[0.7, 1.0]], **f64)
    vel = torch.tensor([[-1.0, 0.3]], **f64)
    box = torch.tensor([[0.0, -5.0, 5.0, 5.0]], **f64)
    g = make_ghosts(pos, vel, torch.zeros(1, dtype=torch.long), box, torch.tensor([0]), torch.tensor([0]))
    assert torch.allclose(g.pos, torch.tensor([[-0.7, 1.0]], **f64))
    allp, allv = torch.cat([pos, g.pos]), torch.cat([vel, g.vel])
    fr = pair_frame(allp, allv, torch.tensor([0.5, 0.5], **f64), torch.tensor([0]), torch.tensor([1]), 0.5)
    assert math.isclose(float(fr.t_star), 0.2, abs_tol=1e-12)
    assert torch.allclose(fr.n, torch.tensor([[-1.0, 0.0]], **f64))  # from the body into the wall


def test_invariant_features_do_not_change_under_rotation_and_translation():
    g = torch.Generator().manual_seed(0)
    pos = torch.rand(6, 2, generator=g, **f64) * 4
    vel = torch.rand(6, 2, generator=g, **f64) * 4 - 2
    rad = 0.2 + 0.3 * torch.rand(6, generator=g, **f64)
    mass = 0.5 + torch.rand(6, generator=g, **f64)
    i, j = torch.triu_indices(6, 6, 1)
    c, s = math.cos(0.7), math.sin(0.7)
    rot = torch.tensor([[c, -s], [s, c]], **f64)

    def feats(p, v):
        fr = pair_frame(p, v, rad, i, j, DT)
        e = torch.ones(len(i), **f64)
        return (edge_features("invariant", fr, p, i, j, 1 / mass, e, 0 * e, DT),
                node_features("invariant", p, v, mass, rad, torch.ones(6, **f64), torch.zeros(6, **f64)), fr)

    ea, na, fa = feats(pos, vel)
    eb, nb, fb = feats(pos @ rot.T + torch.tensor([5.0, -3.0], **f64), vel @ rot.T)
    assert torch.allclose(ea, eb, atol=1e-10) and torch.allclose(na, nb, atol=1e-12)
    assert torch.allclose(fa.n @ rot.T, fb.n, atol=1e-10)
