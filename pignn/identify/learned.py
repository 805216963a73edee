"""``method=learned``: amortised inference, one batched network pass per stage for a whole batch.

Three calls, as in learning_to_simulate: the window's features (``features.py``, NumPy), the
network (``network.py``, corrections to a base), then physics: θ = the corrected state at frame H,
log m, e; its backward run through the exact engine gives the contacts (and so the groups, as for
``method=fit``), and the exact engine forecasts from it.

An identifier is a sequence of passes (iterative amortised inference): the first corrects the
kinematic reading; each later one reads the features rebuilt around the estimate before it (above
all, by how much that estimate misses the observed frames) and corrects that estimate. Each pass
is trained on its predecessors' outputs (``training.py``). ``refine=K`` then runs K
Levenberg–Marquardt iterations of ``fit.py`` from θ.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch_geometric.data import Batch, Data

from ..model.checkpoint import SCHEMA_VERSION
from ..physics.symmetry import rotation_matrices
from .estimate import Estimate, from_fit, from_theta
from .features import WindowFeatures, window_features
from .config import RefineConfig
from .config import load as load_config
from .fit import E_BOUNDS, backward_contacts, refine_many, screened_restarts
from .network import POS_SCALE, VEL_SCALE, IdentifyNet
from .observation import Observation
from .solver_model import pack, unpack
from .starts import noise_level

PRETRAINED = Path(__file__).resolve().parents[1] / "pretrained" / "identify.ckpt"
CHECKPOINT_KIND = "pignn.identify"  # the marker an identify checkpoint carries in its hyper-parameters


def as_graph(feat: WindowFeatures) -> Data:
    """One window as a PyG graph (float32 features; the base reading rides along for the loss)."""
    f32 = lambda a: torch.as_tensor(np.asarray(a), dtype=torch.float32)  # noqa: E731
    return Data(node_vec=f32(feat.node_vec), node_scalar=f32(feat.node_scalar),
                edge_index=torch.as_tensor(feat.edge_index), edge_vec=f32(feat.edge_vec),
                edge_scalar=f32(feat.edge_scalar), num_nodes=len(feat.node_vec))


def network_inputs(batch, rotation: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """x (N, F_node), edge_attr (E, F_edge), the vector features turned by ``rotation`` (B, 2, 2) of
    their graph first (training's augmentation), then flattened beside the scalars."""
    node_vec, edge_vec = batch.node_vec, batch.edge_vec
    if rotation is not None:
        node_vec = torch.einsum("nij,ncj->nci", rotation[batch.batch], node_vec)
        edge_vec = torch.einsum("nij,ncj->nci", rotation[batch.batch[batch.edge_index[0]]], edge_vec)
    x = torch.cat([node_vec.flatten(1), batch.node_scalar], dim=-1)
    edge_attr = torch.cat([edge_vec.flatten(1), batch.edge_scalar], dim=-1)
    return x, edge_attr


def load_identifier(path=None) -> nn.ModuleList:
    """The passes of an identify checkpoint (``pretrained/identify.ckpt`` when ``path`` is None), first
    pass first."""
    path = Path(path) if path is not None else PRETRAINED
    if not path.is_file():
        raise ValueError(f"checkpoint={path}: no such file")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
        hp = ckpt["hyper_parameters"]["cfg"]
        assert hp["kind"] == CHECKPOINT_KIND
    except Exception:
        raise ValueError(f"checkpoint={path}: not an identify checkpoint (python -m pignn.train "
                         "+experiment=identify makes one)") from None
    shapes = [*hp.get("frozen_shapes", []), [hp["hidden"], hp["layers"]]]
    passes = nn.ModuleList(IdentifyNet(hp["node_dim"], hp["edge_dim"], hidden, layers) for hidden, layers in shapes)
    state = ckpt["state_dict"]
    for k, net in enumerate(passes):  # the frozen passes are frozen.0, frozen.1, ...; the pass trained last is net
        prefix = "net." if k == len(passes) - 1 else f"frozen.{k}."
        net.load_state_dict({key.removeprefix(prefix): v for key, v in state.items() if key.startswith(prefix)})
    return passes.eval()


def passes_digest(passes) -> str:
    """A short hash of the passes' weights: the key of the training windows built on their outputs."""
    h = hashlib.sha256()
    for net in passes:
        for key, value in net.state_dict().items():
            h.update(key.encode())
            h.update(value.detach().cpu().numpy().tobytes())
    return h.hexdigest()[:12]


def ship_checkpoint(src, dst=PRETRAINED) -> Path:
    """Copy a training checkpoint's weights and hyper-parameters, without the optimizer state (a third
    of the size), to ``dst``: how ``pretrained/identify.ckpt`` was made from its run's best epoch."""
    ckpt = torch.load(src, map_location="cpu", weights_only=True)
    small = {k: ckpt[k] for k in ("state_dict", "hyper_parameters", "epoch", "global_step")}
    small["pignn"] = {"schema": SCHEMA_VERSION, "kind": "identify"}  # model/checkpoint.py's schema entry
    torch.save(small, dst)
    load_identifier(dst)  # refuse to ship what would not load
    return Path(dst)


@torch.no_grad()
def run_passes(passes, observations: list[Observation], rotations: int = 1
               ) -> tuple[list[WindowFeatures], list[tuple] | None]:
    """The features each window shows the last of ``passes``, and that pass's output per window
    (θ (5N+1,), log-m standard deviation (N,), e standard deviation); (the first features, None)
    when there are no passes. One batched network call per pass, each averaged over ``rotations``
    turns of the windows (``_corrected``; training builds its windows from one look)."""
    feats = [window_features(obs) for obs in observations]
    thetas = None
    for k, net in enumerate(passes):
        if k:
            feats = features_around(observations, feats, thetas)
        thetas = _corrected(net, feats, rotations)
    return feats, thetas


def features_around(observations: list[Observation], feats: list[WindowFeatures], thetas: list[tuple]
                    ) -> list[WindowFeatures]:
    """The features around a pass's estimates ``thetas`` (as ``run_passes`` gives them), on the same
    kinematic reading as ``feats``: what the next pass reads."""
    return [window_features(obs, unpack(theta, obs.n), f.reading)
            for obs, f, (theta, _, _) in zip(observations, feats, thetas)]


def learned_thetas(passes, observations: list[Observation], rotations: int | None = None) -> list[tuple]:
    """Per window (θ (5N+1,), log-m standard deviation (N,), e standard deviation) after every pass,
    each pass averaged over ``rotations`` turns of the window (None: ``learned.rotations`` of
    ``conf/identify.yaml``)."""
    if not len(passes):
        raise ValueError("an identifier needs at least one pass")
    return run_passes(passes, observations, rotations if rotations is not None else load_config("learned").rotations)[1]


def _corrected(net: IdentifyNet, feats: list[WindowFeatures], rotations: int = 1) -> list[tuple]:
    """One pass over a batch: each window's base corrected by the network. With ``rotations`` R > 1
    the network reads every window turned by 2πk/R (k < R; its training saw every turn), all in one
    call, and each output is turned back before they are averaged: the corrections are then exactly
    equivariant to those turns, and less noisy than one look's."""
    graphs = [as_graph(f) for f in feats]
    batch = Batch.from_data_list(graphs * rotations)
    turns = _turns(rotations).repeat_interleave(len(graphs), dim=0)  # (R·B, 2, 2), look k is block k
    x, edge_attr = network_inputs(batch, turns if rotations > 1 else None)
    out = net(x, batch.edge_index, edge_attr, batch.batch, batch.num_graphs)
    state = out["state"].view(-1, 2, 2)  # (R·N, [Δp, Δv], xy) in each look's frame
    state = torch.einsum("nji,ncj->nci", turns[batch.batch], state).reshape(rotations, -1, 4)
    looks = {"state": state, **{k: out[k].view(rotations, -1) for k in ("log_m", "log_m_var", "e", "e_var")}}
    out = {k: v.mean(0).double().numpy() for k, v in looks.items()}
    thetas, start = [], 0
    for k, f in enumerate(feats):
        rows = slice(start, start + len(f.base_pos))
        start = rows.stop
        state = out["state"][rows]
        e = float(np.clip(f.base_e + out["e"][k], *E_BOUNDS))
        theta = pack(f.base_pos + POS_SCALE * state[:, :2], f.base_vel + VEL_SCALE * state[:, 2:],
                     f.base_log_m + out["log_m"][rows], e)
        thetas.append((theta, np.exp(0.5 * out["log_m_var"][rows]), float(np.exp(0.5 * out["e_var"][k]))))
    return thetas


def _turns(rotations: int) -> torch.Tensor:
    """(R, 2, 2) rotations by 2πk/R, k = 0 .. R − 1 (float32, as the network reads)."""
    return rotation_matrices(torch.arange(rotations, dtype=torch.float64) * (2 * np.pi / rotations)).float()


def learned_estimates(observations: list[Observation], steps: int, checkpoint=None, refine_iterations: int = 0,
                      net: nn.ModuleList | None = None, tol: float = 0.0, refine_cfg: RefineConfig | None = None,
                      rotations: int | None = None) -> list[Estimate]:
    """The learned estimate of each window; ``net``: the passes of ``load_identifier``, when already loaded;
    each pass averaged over ``rotations`` turns of the window (None: ``conf/identify.yaml``'s
    ``learned.rotations``).

    ``refine_iterations`` > 0: then refined by LM from it, all windows side by side. Where the refined
    guess stays above ``retry`` times the noise's expected cost (another local minimum), screened
    restarts are refined beside it and the lowest cost is kept; the result stands where it passes
    :func:`explains_window`, else the learned guess does (``refine_cfg``: ``conf/identify.yaml``'s
    ``refine`` section when None)."""
    net = net if net is not None else load_identifier(checkpoint)
    learned = [(_checked(obs, theta), log_std, e_std)
               for obs, (theta, log_std, e_std) in zip(observations, learned_thetas(net, observations, rotations))]
    if not refine_iterations:
        return [from_theta(obs, run[0], run[2], steps, log_std, e_std)
                for obs, (run, log_std, e_std) in zip(observations, learned)]
    cfg = refine_cfg if refine_cfg is not None else load_config("refine")
    refined = refine_many(observations, [run[0] for run, _, _ in learned], refine_iterations, tol)
    retry = [k for k, (obs, result) in enumerate(zip(observations, refined))
             if not explains_window(obs, result.cost, cfg.retry, cfg.noise_floor)]
    if retry and cfg.starts:
        restarts = screened_restarts([observations[k] for k in retry], [refined[k].theta for k in retry],
                                     cfg.screen, cfg.starts, cfg.seed)
        owners = [k for k, thetas in zip(retry, restarts) for _ in thetas]
        for k, result in zip(owners, refine_many([observations[k] for k in owners],
                                                 [theta for thetas in restarts for theta in thetas],
                                                 refine_iterations, tol)):
            if result.cost < refined[k].cost:
                refined[k] = result
    return [from_fit(obs, result, steps) if explains_window(obs, result.cost, cfg.gate, cfg.noise_floor)
            else from_theta(obs, run[0], run[2], steps, log_std, e_std)
            for obs, result, (run, log_std, e_std) in zip(observations, refined, learned)]


def explains_window(obs: Observation, cost: float, gate: float, noise_floor: float) -> bool:
    """Whether a θ of cost Σ r² (m²) explains the observed frames to their noise: cost ≤ gate · M σ̂²,
    M the residual count, σ̂ the window's noise (given, else estimated; at least ``noise_floor``).
    A refine that ends above it sits in another local minimum of the cost (a wrong contact
    order, a wrong mass ratio), and the learned guess it started from forecasts better there."""
    sigma = max(noise_level(obs), noise_floor)
    return cost <= gate * obs.observed.size * sigma**2


def _checked(obs: Observation, theta: np.ndarray) -> tuple:
    """(θ clipped, cost, contacts) of the network's guess; the kinematic reading alone where the engine
    cannot run the window from it (a wild guess: a huge speed, a collapse)."""
    run = backward_contacts(obs, theta) or backward_contacts(obs, _base_theta(obs))
    if run is None:
        raise ValueError(f"{obs.source}: the engine cannot run the window from the learned guess")
    return run


def _base_theta(obs: Observation) -> np.ndarray:
    """The kinematic reading alone: where the network's guess is one the engine cannot run."""
    f = window_features(obs)
    return pack(f.base_pos, f.base_vel, f.base_log_m, f.base_e)
