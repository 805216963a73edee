"""Training throughput of each processor variant, measured side by side on the same batches.

``python -m pignn.bench suite=train``: forward + backward + optimiser step of the loss on real
training windows of the default dataset (2-frame unrolled), for attention on/off and the
impulse/node decoders, interleaved round by round so that machine noise hits every variant alike.
Reports windows (graphs) per second and the ratio to the default model.
"""
from __future__ import annotations

import time
from pathlib import Path

import torch

from ..data.datamodule import RolloutDataModule
from ..model.checkpoint import simulator_from_config
from ..physics.contact_kernel import kinetic_energy, momentum_scale
from ..reports.report import markdown_table
from ..training import losses
from ..training.module import state_of

VARIANTS = {
    "default (learned response in the event loop)": {},
    "no attention": {"attention": False},
    "node decoder (paper features)": {"decoder": "node", "kinematics": "frame", "features": "paper"},
    "full graph": {"graph_kind": "full"},
    "hybrid (solver prior + correction)": {"prior": True, "kinematics": "frame"},
}
GRAPH_KEYS = ("graph_kind", "features")  # a variant's keys that live in conf/graph, not conf/model


def run_train_bench(cfg: dict, out_dir: Path, rounds: int = 5, batches: int = 10) -> dict:
    torch.set_num_threads(int(cfg.get("threads") or 1))
    dm = RolloutDataModule(cfg["data"], margin=cfg["graph"]["contact_margin"])
    dm.setup()
    loader = dm.train_dataloader()
    data = [b for _, b in zip(range(batches), loader)]
    sims = {}
    for name, change in VARIANTS.items():
        c = {**cfg, "model": {**cfg["model"], **{k: v for k, v in change.items() if k not in GRAPH_KEYS}},
             "graph": {**cfg["graph"], "kind": change.get("graph_kind", cfg["graph"]["kind"]),
                       "features": change.get("features", cfg["graph"]["features"])}}
        sim = simulator_from_config(c)
        sim.fit_normaliser([state_of(b, 0) for b in data[:2]])
        sims[name] = (sim, torch.optim.AdamW(sim.parameters(), lr=1e-4))
    seconds = dict.fromkeys(sims, 0.0)

    def step(sim, opt, batch):
        state = state_of(batch, 0)
        e = kinetic_energy(state.vel, state.mass, state.batch, batch.num_graphs).clamp_min(1e-12)
        p = momentum_scale(state.vel, state.mass, state.batch, batch.num_graphs).clamp_min(1e-12)
        out = sim(state)
        terms = losses.step_terms(out.pos_raw, out.vel, batch.pos[:, 1], batch.vel[:, 1], state.mass,
                                  state.radius, state.batch, batch.num_graphs, out.edge_index, state.box, e, p)
        opt.zero_grad()
        sum(terms.values()).backward()
        opt.step()

    for sim, opt in sims.values():  # warm-up
        step(sim, opt, data[0])
    for _ in range(rounds):
        for name, (sim, opt) in sims.items():
            t0 = time.perf_counter()
            for batch in data:
                step(sim, opt, batch)
            seconds[name] += time.perf_counter() - t0
    windows = rounds * sum(b.num_graphs for b in data)
    base = windows / seconds[next(iter(VARIANTS))]
    rows = [{"variant": name, "windows_per_s": windows / s, "vs_default": windows / s / base}
            for name, s in seconds.items()]
    table = markdown_table(rows, ("variant", "windows_per_s", "vs_default"))
    text = (f"# Training throughput\n\n{batches} batches of {cfg['data']['batch_size']} windows, "
            f"{rounds} interleaved rounds, {torch.get_num_threads()} torch thread(s).\n\n{table}\n")
    (Path(out_dir) / "train_bench.md").write_text(text)
    return {"rows": rows, "markdown": text}
