"""On-policy refit of the learned response: its head fitted to the exact engine's answer, on the contacts the
model itself meets.

Training through rollouts (``pignn.train``) reaches a contact's law only through the bodies it moves, and a
sliding contact is a small share of them; what is left after it is a per-contact error of a few thousandths in
β and g. Pile-ups of 20 rough disks amplify that much (the exact law with N(0, 0.003²) noise on β inside the
model's own loop scores 0.943 there, not 1.000). A refit round closes in on it directly:

1. draw scenes (``python -m pignn.refit``: by default of the DESIGN §6 suites; :func:`training_scenes`: of the
   checkpoint's own training distribution), from the stream ``refit``, which no split or suite draws from, and
   roll the model out, recording every contact it answers, with the head's input (the contact in its pair
   frame and both bodies' graph context) as the rollout computed it;
2. label each contact with the exact engine's answer to that same contact, J* (``loss.contact``'s label:
   eq. 4 along n, Coulomb along t), and fit the head alone to it (Adam, cosine schedule, the loss
   |J − J*| / (m_r w) of :func:`~pignn.training.losses.contact_errors`, with the run's training noise at
   the bounds, so that elastic and frictionless contacts keep their outputs past the bounds).

The next round records again, from the refitted model (the contacts it meets now), as DAgger does. Only the
head changes: the graph network, the structure that conserves momentum, and the bounds that keep energy from
rising are untouched, so every guarantee of the response holds for any result. The response never sees J*: it
is only scored by it, as in ``loss.contact``. Each round is scored on the contacts of held-out scenes (the
stream ``refit_check``), before and after.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import torch
from torch import Tensor
from tqdm.auto import tqdm

from ..data.dataset import generator_config, sampler_config
from ..data.sampler import STREAMS, sample_scenes
from ..model.api import PretrainedModel
from ..model.response import ContactResponse, slip_mass
from .losses import contact_miss, exact_contact_answer

CHECK_SHARE = 0.5  # held-out scenes per round, as a share of the fitted ones


@dataclass
class RecordedContacts:
    """Contacts the response answered in a rollout (K of them), with what the refit needs of each."""

    inputs: Tensor      # (K, D) float32: the head's input as the rollout computed it
    approach: Tensor    # (K,) a
    slip: Tensor        # (K,) s
    m_r: Tensor         # (K,) reduced mass
    m_slip: Tensor      # (K,) the slip's mass
    normal: Tensor      # (K, 2)
    tangent: Tensor     # (K, 2)
    exact: Tensor       # (K, 2) J*, the exact engine's answer
    scale: Tensor       # (K,) m_r w, the impulse scale of the error
    restitution: Tensor  # (K,) e
    rough: Tensor       # (K,) bool: the contact's batch was rough

    def __len__(self) -> int:
        return len(self.approach)

    def take(self, idx: Tensor) -> "RecordedContacts":
        return RecordedContacts(**{f.name: getattr(self, f.name)[idx] for f in fields(self)})

    @staticmethod
    def cat(parts: list["RecordedContacts"]) -> "RecordedContacts":
        if not parts:
            raise ValueError("refit: the rollouts met no contact (draw more scenes)")
        return RecordedContacts(**{f.name: torch.cat([getattr(p, f.name) for p in parts]) for f in fields(parts[0])})


def response_of(model: PretrainedModel) -> ContactResponse:
    """The model's bounded learned response; ValueError for any other model."""
    response = getattr(model.simulator, "decoder", None)
    if not isinstance(response, ContactResponse) or response.form != "bounded":
        raise ValueError("refit: the checkpoint has no bounded learned response (model.kinematics=events, "
                         "model.response=bounded)")
    return response


def record_contacts(model: PretrainedModel, scenes: list, frames: int | None = None) -> tuple[RecordedContacts, list]:
    """Roll ``scenes`` out with ``model`` (``frames`` each; None: each scene's own): every contact its response
    answered, and the trajectories (the same as ``model.rollout(scenes, frames)``: the recording answers each
    contact as the response's own forward does)."""
    response = response_of(model)
    parts: list[dict] = []

    def answer(c, h):
        inputs, approach, slip = response.head_inputs(c, h)
        exact, scale = exact_contact_answer(c)
        m_slip = slip_mass(c)
        parts.append(dict(inputs=inputs, approach=approach, slip=slip, m_r=c.reduced_mass, m_slip=m_slip,
                          normal=c.normal, tangent=c.tangent, exact=exact, scale=scale, restitution=c.restitution,
                          rough=torch.full_like(slip, c.is_rough, dtype=torch.bool)))
        return response.bounded_impulse(response.head(inputs).double(), approach, slip, c.reduced_mass, m_slip,
                                        c.normal, c.tangent)

    was_training = response.training
    response.eval()  # no training noise in the rollout: the contacts are the ones inference meets
    response.forward = answer  # an instance attribute: the module's own forward is back after ``del``
    try:
        trajectories = model.rollout(scenes, frames)
    finally:
        del response.forward
        response.train(was_training)
    # the rollout ran in inference mode; a clone outside it is an ordinary tensor that autograd may use
    parts = [RecordedContacts(**{k: v.detach().clone() for k, v in p.items()}) for p in parts]
    return RecordedContacts.cat(parts), trajectories


def contact_scores(response: ContactResponse, rec: RecordedContacts) -> dict:
    """Mean impulse error |J − J*| / (m_r w) over ``rec``, and the rebound's and the slip ratio's mean absolute
    errors against the exact answer (rough contacts for β; a contact with no slip has no β and is left out)."""
    was_training = response.training
    response.eval()
    with torch.no_grad():
        out = response.head(rec.inputs).double()
        impulse = response.bounded_impulse(out, rec.approach, rec.slip, rec.m_r, rec.m_slip, rec.normal, rec.tangent)
        error = contact_miss(impulse, rec.exact, rec.scale)
        rebound = (impulse * rec.normal).sum(-1) / (rec.m_r * rec.approach) - 1.0
        exact_rebound = (rec.exact * rec.normal).sum(-1) / (rec.m_r * rec.approach) - 1.0
        slipping = rec.rough & (rec.slip.abs() > 1e-9)
        keep = 1.0 + (impulse * rec.tangent).sum(-1)[slipping] / (rec.m_slip * rec.slip)[slipping]
        exact_keep = 1.0 + (rec.exact * rec.tangent).sum(-1)[slipping] / (rec.m_slip * rec.slip)[slipping]
    response.train(was_training)
    return {"contacts": len(rec), "contact_error": error.mean().item(),
            "rebound_error": (rebound - exact_rebound).abs().mean().item(),
            "slip_ratio_error": (keep - exact_keep).abs().mean().item() if slipping.any() else float("nan")}


def fit_head(response: ContactResponse, rec: RecordedContacts, steps: int, lr: float, batch: int, seed: int,
             noise: float, progress: bool = True) -> float:
    """Fit ``response.head`` alone to the recorded contacts' exact answers, ``batch`` contacts a step drawn
    uniformly; the last step's loss."""
    generator = torch.Generator().manual_seed(seed)
    optimizer = torch.optim.Adam(response.head.parameters(), lr)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, steps)
    noise_before, was_training = response.output_noise, response.training
    response.output_noise = noise
    response.train()
    loss = torch.zeros(())
    # the training noise draws from torch's global generator: seeded here, the caller's stream left as it was
    try:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            for _ in tqdm(range(steps), desc="refit", disable=not progress, leave=False):
                part = rec.take(torch.randint(len(rec), (batch,), generator=generator))
                impulse = response.bounded_impulse(response.head(part.inputs).double(), part.approach, part.slip,
                                                   part.m_r, part.m_slip, part.normal, part.tangent)
                loss = contact_miss(impulse, part.exact, part.scale).mean()
                if not torch.isfinite(loss):
                    raise ValueError("refit: the loss turned non-finite (lower lr)")
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
                schedule.step()
    finally:
        response.output_noise = noise_before
        response.train(was_training)
    return loss.item()


def training_scenes(cfg: dict, seed: int):
    """Scene draws of a run config's training distribution: ``draw(stream, k)`` gives the k-th draw's ``count``
    scenes from [seed, STREAMS[stream], k] (``stream``: ``refit`` or ``refit_check``)."""
    sampler = sampler_config(generator_config(cfg["data"]), "train")

    def draw(stream: str, k: int, count: int) -> list:
        return sample_scenes(sampler, count, [seed, STREAMS[stream], k])
    return draw


def refit_response(model: PretrainedModel, draw, rounds: int, scenes: int, steps: int, lr: float, batch: int,
                   seed: int, noise: float, progress: bool = True, on_round=None, frames: int | None = None) -> list[dict]:
    """Refit ``model``'s response head in place, ``rounds`` times (module docstring), on the scenes of
    ``draw(stream, k, count)`` (:func:`training_scenes`, or the CLI's suites): ``scenes`` of the ``refit`` stream a
    round, and half as many of ``refit_check`` held out. One dict a round: its contacts and the held-out scores
    before and after (``contact_error``, ``rebound_error``, ``slip_ratio_error``), each also handed to
    ``on_round`` as the round ends. ``frames``: how far each fitted scene is rolled out (None: its own steps;
    further, the contacts of long rollouts join, such as the grazing ones a box gathers over time).
    The held-out scenes keep their own steps."""
    response = response_of(model)
    held_out = draw("refit_check", 0, max(1, int(scenes * CHECK_SHARE)))
    after = contact_scores(response, record_contacts(model, held_out)[0])
    history = []
    for round_ in range(rounds):
        fitted, _ = record_contacts(model, draw("refit", round_, scenes), frames)
        before = after  # the model the last round left, on the same held-out scenes
        loss = fit_head(response, fitted, steps, lr, batch, seed + round_, noise, progress)
        after = contact_scores(response, record_contacts(model, held_out)[0])
        history.append({"round": round_ + 1, "fitted_contacts": len(fitted), "loss": loss,
                        "before": before, "after": after})
        if on_round is not None:
            on_round(history[-1])
    return history


def round_line(entry: dict) -> str:
    """One round of :func:`refit_response` as a line."""
    b, a = entry["before"], entry["after"]
    return (f"round {entry['round']}: {entry['fitted_contacts']} contacts fitted; held-out contact error "
            f"{b['contact_error']:.5f} -> {a['contact_error']:.5f}, rebound {b['rebound_error']:.5f} -> "
            f"{a['rebound_error']:.5f}, slip ratio {b['slip_ratio_error']:.5f} -> {a['slip_ratio_error']:.5f}")
