"""The learned collision response: what comes out of one contact, decided by the network.

The frame solver (``physics/frame_solver.py``) finds each contact of a frame in time order
and hands it over as :class:`~pignn.physics.frame_solver.Contacts`; this module answers with
the impulse. Everything the answer depends on is learned: the map from the approach, the slip,
e, μ and the masses to the outgoing contact velocity. What stays structure is units and
conservation. In the pair frame (n first → second body, t = ẑ × n)::

    u = v₂ − v₁         a = −u·n > 0, the normal approach speed
    s                   the slip of the contact points: u·t − ω₁ r₁ − ω₂ r₂ (u·t for a smooth batch)
    x                   [a, |s|, σ u·t] / |(a, s)|, a / (a + |s|), e, μ, 4 m_r/(m₁+m₂), wall   (σ = sign s)
                        and, with ``features="log"``, ln(a/|s|), ln μ, ln(1 + e) (:func:`log_features`)
    (g, β)              = MLP(x, context)
    u_n' = g a          s' = β s                       the outgoing normal speed and slip
    J_n = m_r (u_n' − u·n)    J_t = m_t (s' − s)       J = J_n n + J_t t on the second body, −J on the first

with m_t the slip's mass (m_r / 3 for uniform disks, whose r²/I = 2/m; m_r for a smooth batch,
where no disk turns). The loop applies ±J/m and the torque −r J_t / I, so momentum and angular
momentum are conserved for any weights.

**Energy cannot rise** (``form="bounded"``, the default). A contact changes the pair's kinetic
energy, spin included, by exactly ½ m_r (u_n'² − u_n²) + ½ m_t (s'² − s²): the impulse's
normal and tangential parts decouple for disks. So g ∈ [0, 1] and β ∈ [−1, 1] make every
contact lose energy or keep it, for any weights; the bounds are clamps, so "keep all of it"
(g = 1, β = 1) is an output the network reaches exactly, not a limit it approaches, and an
elastic contact repeated ten thousand times does not drift. g ≥ 0 also means a pair never leaves
a contact still approaching. ``form="free"`` is the earlier response, kept for the checkpoints
trained with it: g = softplus (unbounded) and a free tangential change τ of the relative velocity.

**Slip that friction only slows** (``slip_floor``, ``model.slip_floor``; 0 by default, −1 in checkpoints
from before it). β's lower bound: with 0, β ∈ [0, 1], so a contact can stop the slip of its contact
points or slow it, never reverse it; every raw slip output at or below 0 gives β = 0 exactly, a half-line
of outputs rather than a narrow band about one point. With −1, β ∈ [−1, 1]: a contact may also reverse the
slip (as a superball's does), and sticking is only the raw outputs about 0. Either way |β| ≤ 1, so energy
still cannot rise. This is a bound, as g ∈ [0, 1] is, not a friction law: nothing says when a contact stops
its slip, or by how much it slows it; the network says that. Why: refitting a trained response's head
(the six-stage model's) alone on the contacts of seed-5 rough rollouts (3,000 steps, scored on seed 6),
the β error of the contacts that stick fell from 0.013 (β ∈ [−1, 1], stick zone 0.05) to 0.0015, and
the mean over all from 0.027 to 0.011.

**Exact sticking, if the network says so** (``stick_zone`` δ, ``model.stick_zone``; 0 by default and
in checkpoints from before it). A raw slip output |b| ≤ δ gives β = 0 exactly (the contact points
leave without slip), the rest is shrunk onto [−1, 1] as sign(b)(|b| − δ)/(1 − δ): sticking becomes
a region of outputs, as keeping all the energy is, and not one point the weights approach. This
is no friction law (nothing says when a contact sticks, or how far it slides), and |β| ≤ 1 still.

**Noise at the bounds in training** (``output_noise`` σ, the run config's ``loss.response_noise``).
In training, a raw output past its bound or within a few σ inside it gets N(0, σ²) before the
clamp (:func:`noise_at_bounds`); outputs further inside are left alone. A contact whose truth sits
on a bound (elastic g = 1, a dead stop g = 0, frictionless β = 1) is then wrong in training
whenever the noise carries its output back inside, so the loss pushes the raw output a few σ past
the bound, where inference (no noise) gives the bound exactly. Without it, the raw rebounds of
elastic contacts scatter about 1 by ~0.002, a fifth of them below, and over the thousands of
contacts of a long rollout that small loss piles up past 1 % of the energy. (Noise only on outputs
already past a bound does nothing: an output that approaches the bound from inside has a
vanishing gradient there and never crosses it. Noise on every output, ``band=None``, also works at
the bounds, but blurs the outputs inside them too.)

Hard disks have g = e, and β = 1 at μ = 0; rough ones stick or slide (Coulomb: β = 0 or
1 − 3μ(1 + e) a / |s|). Nothing in here knows that: e and μ enter only as inputs, and the
mirror (s → −s) and the swap of the two bodies give the same contact by construction.

The context of each body is its embedding from the graph network (``network.EncodeProcess``)
over the frame's contact graph; a body with no edge has none (zeros), and a wall has a learned
embedding of its own.
"""
from __future__ import annotations

import torch
from torch import Tensor, nn

from ..physics.contact_kernel import tangential_mass
from ..physics.frame_solver import Contacts
from ..physics.neighbours import dot

FORMS = ("bounded", "free")
FEATURES = ("log", "plain")  # the bounded form's x: with its ratios in log scale too, or without (older checkpoints)
CONTACT_DIM = {"bounded": 9, "free": 5}  # the pair-frame features x, without the context
LOG_DIM = 3  # ln(a/|s|), ln(μ + MU_FLOOR), ln(1 + e)
LOG_RATIO_CLIP = 7.0  # |ln(a/|s|)| beyond this (a/|s| past ~1100 or under 1/1100) reads as the clip
MU_FLOOR = 1e-3  # μ = 0 (a smooth contact) has a finite logarithm
LOG_UNIT = 4.0  # the log features are divided by this, to the O(1) size of the other inputs
MIN_APPROACH = 1e-12  # m/s: the unit a is never 0 (a contact only fires while approaching)
# per-contact cap on the gradient that reaches (g, β) in training: through a resting or grazing contact
# later in the frame, the contact time's derivative (~1/√disc) can pass 1e38, which overflows the head's
# float32 (seen once in 400 steps of the shipped recipe, whose e = 0 contacts leave pairs touching at rest)
OUTPUT_GRAD_CAP = 1e6


def pair_frame_features(c: Contacts) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """The free form's x (K, 5) float64, the tangent t (K, 2), the approach speed a (K,) and s = sign(u·t) (K,)."""
    n, u = c.normal, c.rel_vel
    t = c.tangent
    u_n, u_t = dot(u, n), dot(u, t)
    speed = torch.hypot(u_n, u_t).clamp_min(MIN_APPROACH)
    approach = (-u_n).clamp_min(MIN_APPROACH)
    sign = torch.where(u_t < 0, -torch.ones_like(u_t), torch.ones_like(u_t))
    x = torch.stack([u_n / speed, u_t.abs() / speed, c.restitution, _mass_share(c), c.is_wall.to(u.dtype)], dim=1)
    return x, t, approach, sign


def slip_mass(c: Contacts) -> Tensor:
    """The mass of the slip m_t (K,): m_r / 3 for rough uniform disks, m_r for a smooth batch (no disk turns)."""
    return tangential_mass(c.reduced_mass) if c.is_rough else c.reduced_mass


def _mass_share(c: Contacts) -> Tensor:
    """4 m_r/(m₁+m₂): 1 for equal masses, 0 against a wall."""
    share = 4.0 * c.reduced_mass / (c.m_first + c.m_second)
    return torch.where(c.is_wall, torch.zeros_like(share), share)


def slip_frame_features(c: Contacts, use_friction: bool = True, logs: bool = False) -> tuple[Tensor, Tensor, Tensor]:
    """The bounded form's x (K, 9), with ``logs`` (K, 12) float64, the approach speed a (K,) and the slip s (K,)."""
    u_t = dot(c.rel_vel, c.tangent)
    slip = c.slip if c.is_rough else u_t
    approach = (-dot(c.rel_vel, c.normal)).clamp_min(MIN_APPROACH)
    size = torch.hypot(approach, slip)
    sign = torch.where(slip < 0, -torch.ones_like(slip), torch.ones_like(slip))
    friction = c.friction if c.is_rough and use_friction else torch.zeros_like(slip)
    x = torch.stack([approach / size, slip.abs() / size, sign * u_t / size, approach / (approach + slip.abs()),
                     c.restitution, friction, _mass_share(c), c.is_wall.to(slip.dtype),
                     torch.full_like(slip, float(c.is_rough))], dim=1)
    if logs:
        x = torch.cat([x, log_features(approach, slip, friction, c.restitution)], dim=1)
    return x, approach, slip


def log_features(approach: Tensor, slip: Tensor, friction: Tensor, restitution: Tensor) -> Tensor:
    """[ln(a/|s|), ln(μ + MU_FLOOR), ln(1 + e)] / LOG_UNIT (K, 3), the first clipped at ±LOG_RATIO_CLIP.

    Why: an MLP of SiLU units builds a sum of its inputs in one linear layer, but a product or a
    quotient only as a curve it has to fit, and the fit is poorest where the inputs are small. A
    rough contact's answer turns on how the approach compares with the slip, and on μ and e, all at
    once; in log scale such a product is a sum. Measured on synthetic rough contacts, the head of
    the shipped size trained alike: slip error 0.022 m/s plain, 0.0086 m/s with these (β error at
    μ < 0.1: 0.089 and 0.020). No law is in here: these are the same inputs, in another scale."""
    ratio = torch.log(approach / slip.abs().clamp_min(MIN_APPROACH)).clamp(-LOG_RATIO_CLIP, LOG_RATIO_CLIP)
    return torch.stack([ratio, torch.log(friction + MU_FLOOR), torch.log1p(restitution)], dim=1) / LOG_UNIT


class _ClampPassingGradient(torch.autograd.Function):
    """x clamped to [lo, hi] exactly, with the gradient of the identity (a straight-through clamp):
    a contact whose output sits past a bound still learns (a plain clamp's zero gradient there would
    freeze it, and at the start of training half the outputs lie below 0). The gradient is capped at
    ``OUTPUT_GRAD_CAP`` per contact."""

    @staticmethod
    def forward(x: Tensor, lo: float, hi: float) -> Tensor:
        return x.clamp(lo, hi)

    @staticmethod
    def setup_context(ctx, inputs, output):
        pass

    @staticmethod
    def backward(ctx, grad: Tensor):
        return grad.clamp(-OUTPUT_GRAD_CAP, OUTPUT_GRAD_CAP), None, None  # a NaN stays NaN: the run stops on it


def clamp_passing_gradient(x: Tensor, lo: float, hi: float) -> Tensor:
    """:class:`_ClampPassingGradient`: the value of ``x.clamp(lo, hi)``, the gradient of ``x``
    (without a gradient to record, the plain clamp: the same values, without a Function's ~80 µs a call)."""
    return _ClampPassingGradient.apply(x, lo, hi) if torch.is_grad_enabled() else x.clamp(lo, hi)


REBOUND_BOUNDS, SLIP_BOUNDS = (0.0, 1.0), (-1.0, 1.0)  # g ∈ [0, 1], β ∈ [−1, 1] at widest: energy cannot rise


BOUND_BAND = 3.0  # σ: the training noise reaches outputs this close to a bound, or past it (the default)


def noise_at_bounds(out: Tensor, sigma: float, band: float | None = BOUND_BAND, stick_zone: float = 0.0,
                    slip_floor: float = SLIP_BOUNDS[0]) -> Tensor:
    """Raw outputs (K, 2) of (g, β) with N(0, σ²) added to each one past its bound or within ``band`` σ
    inside it (β's lower bound ``slip_floor``), and to each raw slip output within ``band`` σ of the stick zone
    or inside it (``band=None``: to every output); the rest untouched (the module docstring: noise at the bounds)."""
    noise = sigma * torch.randn_like(out)
    if band is None:
        return out + noise
    lower = out.new_tensor([REBOUND_BOUNDS[0], slip_floor])
    upper = out.new_tensor([REBOUND_BOUNDS[1], SLIP_BOUNDS[1]])
    near = (out > upper - band * sigma) | (out < lower + band * sigma)
    if stick_zone > 0:
        near[:, 1] |= out[:, 1].abs() < stick_zone + band * sigma
    return out + noise * near


def stick_zone_passing_gradient(b: Tensor, zone: float) -> Tensor:
    """β from the raw slip output b: 0 where |b| ≤ ``zone``, else sign(b) (|b| − zone) / (1 − zone) (so that
    b = ±1 still gives ±1), with the gradient of the identity as the clamps have; b itself when zone = 0."""
    if zone <= 0:
        return b
    shrunk = torch.sign(b) * (b.abs() - zone).clamp_min(0.0) / (1.0 - zone)
    return b + (shrunk - b).detach() if torch.is_grad_enabled() else shrunk


class ContactResponse(nn.Module):
    """Contacts (K) + per-body context (N, H) → impulse on each contact's second body (K, 2), float64.

    ``form``: ``bounded`` (energy cannot rise; see the module docstring) or ``free`` (the earlier
    response). ``use_friction=False`` hides μ from the network (an ablation). ``features``: ``log`` adds
    :func:`log_features` to the bounded form's x, ``plain`` (older checkpoints) does not."""

    def __init__(self, hidden: int = 128, context: int = 128, form: str = "bounded", use_friction: bool = True,
                 stick_zone: float = 0.0, features: str = "plain", slip_floor: float = SLIP_BOUNDS[0]):
        super().__init__()
        if form not in FORMS:
            raise ValueError(f"model.response must be one of {', '.join(FORMS)}, got {form!r}")
        if features not in FEATURES:
            raise ValueError(f"model.response_features must be one of {', '.join(FEATURES)}, got {features!r}")
        self.logs = features == "log" and form == "bounded"  # the free form has no slip to compare with
        if not 0.0 <= stick_zone < 1.0:
            raise ValueError(f"model.stick_zone must be in [0, 1), got {stick_zone!r}")
        if not SLIP_BOUNDS[0] <= slip_floor <= 0.0:
            raise ValueError(f"model.slip_floor must be in [-1, 0], got {slip_floor!r}")
        self.context, self.form, self.use_friction, self.stick_zone = context, form, use_friction, stick_zone
        self.slip_bounds = (float(slip_floor), SLIP_BOUNDS[1])
        self.output_noise = 0.0  # σ of the training noise on (g, β); set by the trainer (loss.response_noise)
        self.noise_band: float | None = BOUND_BAND  # which outputs it reaches (loss.response_noise_band)
        self.on_contact = None  # training: called with (contacts, impulse) after each answer (loss.contact)
        self.wall = nn.Parameter(torch.zeros(context))
        self.head = nn.Sequential(nn.Linear(CONTACT_DIM[form] + LOG_DIM * self.logs + 2 * context, hidden), nn.SiLU(),
                                  nn.Linear(hidden, hidden), nn.SiLU(), nn.Linear(hidden, 2))
        if form == "bounded":  # start from contacts that keep their energy (g = β = 1), not from dead stops (0)
            with torch.no_grad():
                self.head[-1].bias.fill_(1.0)

    def forward(self, c: Contacts, h: Tensor | None) -> Tensor:
        impulse = self._bounded(c, h) if self.form == "bounded" else self._free(c, h)
        if self.on_contact is not None:
            self.on_contact(c, impulse)
        return impulse

    def head_inputs(self, c: Contacts, h: Tensor | None) -> tuple[Tensor, Tensor, Tensor]:
        """The bounded head's input (K, D) float32 (x and the pair's context), the approach speed a (K,) and the slip s (K,)."""
        x, approach, slip = slip_frame_features(c, self.use_friction, self.logs)
        return torch.cat([x.float(), self._context(c, h, len(x), x.device)], dim=1), approach, slip

    def bounded_impulse(self, out: Tensor, approach: Tensor, slip: Tensor, m_r: Tensor, m_slip: Tensor,
                        normal: Tensor, tangent: Tensor) -> Tensor:
        """The impulse on each second body (K, 2) from the head's raw outputs (K, 2) float64: (g, β) bounded (with the
        training noise at the bounds while training), u_n' = g a and s' = β s, J = m_r (g + 1) a n + m_slip (β − 1) s t."""
        if self.training and self.output_noise > 0:
            out = noise_at_bounds(out, self.output_noise, self.noise_band, self.stick_zone, self.slip_bounds[0])
        rebound = clamp_passing_gradient(out[:, 0], *REBOUND_BOUNDS)
        keep = clamp_passing_gradient(stick_zone_passing_gradient(out[:, 1], self.stick_zone), *self.slip_bounds)
        j_n = m_r * (rebound + 1.0) * approach
        j_t = m_slip * (keep - 1.0) * slip
        return j_n[:, None] * normal + j_t[:, None] * tangent

    def _bounded(self, c: Contacts, h: Tensor | None) -> Tensor:
        inputs, approach, slip = self.head_inputs(c, h)
        m_r = c.reduced_mass
        return self.bounded_impulse(self.head(inputs).double(), approach, slip, m_r, slip_mass(c), c.normal, c.tangent)

    def _free(self, c: Contacts, h: Tensor | None) -> Tensor:
        x, t, approach, sign = pair_frame_features(c)
        out = self.head(torch.cat([x.float(), self._context(c, h, len(x), x.device)], dim=1)).double()
        g, tau = nn.functional.softplus(out[:, 0]), out[:, 1]
        u = c.rel_vel
        u_out = (g * approach)[:, None] * c.normal + (dot(u, t) + tau * approach * sign)[:, None] * t
        return c.reduced_mass[:, None] * (u_out - u)

    def _context(self, c: Contacts, h: Tensor | None, k: int, device) -> Tensor:
        """[h₁ + h₂, h₁ ⊙ h₂] (K, 2H), symmetric in the two bodies; zeros without a graph."""
        if h is None or self.context == 0:
            return torch.zeros(k, 2 * self.context, device=device)
        h2 = h.index_select(0, c.second)
        h1 = torch.where(c.is_wall[:, None], self.wall.expand(k, -1), h.index_select(0, c.first.clamp_min(0)))
        return torch.cat([h1 + h2, h1 * h2], dim=1)


def with_log_inputs(state: dict, prefix: str = "decoder.") -> dict:
    """A plain-feature bounded response's weights (a simulator ``state_dict``) for the same response with
    :func:`log_features`: zero weights on the new inputs, so that it starts as the same function (to float32 round-off)
    (fine-tuning a plain checkpoint into the log features); a new dict."""
    key = f"{prefix}head.0.weight"
    w = state[key]
    at = CONTACT_DIM["bounded"]
    return {**state, key: torch.cat([w[:, :at], w.new_zeros(len(w), LOG_DIM), w[:, at:]], dim=1)}
