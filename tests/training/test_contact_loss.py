"""Training the contact response: loss.contact (each contact it answers, scored against the exact
engine's answer to the same contact, training/losses.py) and optim.response_lr_scale (its own rate)."""
from __future__ import annotations

import lightning as L
import pytest
import torch

from pignn import Scene
from pignn.data.datamodule import RolloutDataModule
from pignn.model.api import state_from_scenes
from pignn.model.response import ContactResponse
from pignn.physics import frame_solver as fs
from pignn.physics.contact_kernel import rough_response
from pignn.training import losses
from pignn.training.module import PIGNNModule
from pignn.training.run import normaliser_states
from tests.conftest import TINY, compose


def _rough_scenes():
    return [Scene([[-1.5, 0.0], [1.5, y]], [[2.0, 0.0], [-1.0, 0.0]], [1.0, m], [0.5, 0.4], restitution=e,
                  friction=mu, angular_velocities=[w, -2.0], box=box)
            for y, m, e, mu, w, box in [(0.45, 2.5, 0.9, 0.05, 8.0, None), (0.2, 1.0, 0.5, 0.6, -3.0, None),
                                        (0.6, 0.5, 1.0, 0.3, 0.0, (-2.2, -3.0, 2.2, 3.0))]]


def _frame_contacts(response) -> list:
    """Every (contacts, impulse) the response gives over one frame of the scenes above."""
    seen = []
    s = state_from_scenes(_rough_scenes(), rough=True)

    def spy(c):
        j = response(c)
        seen.append((c, j))
        return j

    fs.resolve_frame(s.pos, s.vel, s.mass, s.radius, s.restitution, s.batch, s.box, 1.0, s.num_scenes,
                     response=spy, spin=s.spin, friction=s.friction)
    return seen


def test_the_exact_answer_scores_zero_and_a_wrong_one_its_relative_distance():
    (c, exact), *_ = _frame_contacts(rough_response)
    assert len(exact) == 3 and c.is_rough  # the three scenes' first contacts, answered at once
    torch.testing.assert_close(losses.contact_errors(c, exact), torch.zeros(len(exact), dtype=exact.dtype),
                               rtol=0, atol=1e-9)
    speed = torch.sqrt((c.rel_vel**2).sum(1) + c.slip**2)  # the contact's speed, slip included
    off = exact + 0.1 * (c.reduced_mass * speed)[:, None] * c.tangent
    torch.testing.assert_close(losses.contact_errors(c, off), torch.full((len(off),), 0.1, dtype=off.dtype),
                               rtol=0, atol=2e-6)  # the smoothing ε = 1e-6


def test_a_disk_spinning_against_a_resting_one_has_a_bounded_error():
    # touching, at rest relative to each other, one spinning: |u| ≈ 0, the slip 2 m/s
    scene = Scene([[0.0, 0.0], [1.0 - 1e-9, 0.0]], [[0.0, 0.0], [-1e-7, 0.0]], [1.0, 1.0], [0.5, 0.5],
                  friction=0.5, angular_velocities=[4.0, 0.0])
    s = state_from_scenes([scene], rough=True)
    seen = []
    fs.resolve_frame(s.pos, s.vel, s.mass, s.radius, s.restitution, s.batch, s.box, 0.1, 1,
                     response=lambda c: seen.append(c) or torch.zeros_like(c.rel_vel), spin=s.spin, friction=s.friction)
    c = seen[0]
    assert float(c.rel_vel.norm()) < 1e-6 and abs(float(c.slip[0])) > 1.9
    assert float(losses.contact_errors(c, torch.zeros_like(c.rel_vel))) < 0.5  # no impulse: off by at most m_t |s|


def test_its_gradient_reaches_the_impulse_and_not_the_answer_it_is_scored_by():
    (c, exact), *_ = _frame_contacts(rough_response)
    impulse = (exact + 0.05).clone().requires_grad_(True)
    losses.contact_errors(c, impulse).sum().backward()
    assert impulse.grad.abs().sum() > 0


def test_the_response_learns_a_rough_contact_law_from_the_term_alone():
    torch.manual_seed(0)
    resp = ContactResponse(hidden=32, context=0, features="log")
    opt = torch.optim.Adam(resp.parameters(), lr=3e-3)

    def error() -> torch.Tensor:
        return torch.cat([losses.contact_errors(c, j) for c, j in _frame_contacts(lambda c: resp(c, None))]).mean()

    start = float(error().detach())
    for _ in range(150):
        opt.zero_grad()
        error().backward()
        opt.step()
    assert start > 0.1 and float(error().detach()) < 0.2 * start


def test_a_run_with_the_term_trains_on_it_and_logs_it(tmp_path):
    cfg = compose(TINY + [f"data.root={tmp_path / 'data'}", "data.friction=[0.0, 1.0]", "data.spin=2.0",
                          "loss.contact=1.0"])
    cfg["trainer"].update(max_epochs=1, logger=False, enable_checkpointing=False)
    dm = RolloutDataModule(cfg["data"], margin=cfg["graph"]["contact_margin"], seed=0)
    dm.prepare_data()
    dm.setup()
    module = PIGNNModule(cfg, normaliser_states=normaliser_states(dm))
    L.Trainer(**cfg["trainer"]).fit(module, datamodule=dm)
    (_, contact), *_ = module.history["train/loss_contact"]
    assert 0 < contact < 10  # a finite distance from the exact engine's answers, logged beside the others
    assert module.sim.decoder.on_contact is None  # the hook is the step's, not left behind


def test_the_term_needs_a_response_that_answers_each_contact():
    cfg = compose(TINY + ["loss.contact=1.0", "+experiment=ablation_frame"])
    with pytest.raises(ValueError, match=r"^config: loss.contact needs model.kinematics=events"):
        PIGNNModule(cfg)


def test_the_response_can_learn_at_its_own_rate():
    module = PIGNNModule(compose(TINY + ["optim.lr=0.002", "optim.response_lr_scale=5"]))
    opt = module.configure_optimizers()["optimizer"]
    rest, response = opt.param_groups
    assert rest["lr"] == 0.002 and response["lr"] == pytest.approx(0.01)
    names = {id(p): n for n, p in module.named_parameters()}
    assert {names[id(p)].split(".")[1] for p in response["params"]} == {"decoder"}
    assert len(rest["params"]) + len(response["params"]) == len(list(module.parameters()))
    plain = PIGNNModule(compose(TINY)).configure_optimizers()["optimizer"]
    assert len(plain.param_groups) == 1
