"""Physics rates by horizon (metrics/horizon.py): rollout bins against one step from the truth."""
import numpy as np

from pignn.data.sampler import SamplerConfig, sample_scenes
from pignn.metrics.horizon import horizon_metrics, horizon_section
from pignn.physics.engines import simulate
from pignn.physics.scene import Trajectory

SCENES = sample_scenes(SamplerConfig(n_bodies=(3,), steps=20), 4, seed=3)
TRUTHS = simulate(SCENES, 20, "exact")


class Exact:
    def rollout(self, scenes, steps):
        return simulate(scenes, steps, "exact")


class Heating:
    """The exact frame, with every speed 0.4 % up per frame: ε_E ≈ 0.8 % a step, adding up."""

    def rollout(self, scenes, steps):
        out = []
        for t in simulate(scenes, steps, "exact"):
            gain = (1.004 ** np.arange(steps + 1))[:, None, None]
            out.append(Trajectory(t.positions, t.velocities * gain, t.dt))
        return out


def test_the_exact_engine_is_compliant_at_every_horizon():
    m = horizon_metrics(Exact(), SCENES, TRUTHS, Exact().rollout(SCENES, 20))
    assert set(m) == {f"{row}/{rate}" for row in ("rollout_1-10", "rollout_11-20", "one_step")
                      for rate in ("compliance", "energy_rate", "momentum_rate")}
    assert all(v == 1.0 for v in m.values())


def test_a_small_error_per_frame_passes_one_step_and_fails_the_rollout():
    model = Heating()
    m = horizon_metrics(model, SCENES, TRUTHS, model.rollout(SCENES, 20))
    assert m["one_step/energy_rate"] == 1.0  # 0.8 % < the 1 % tolerance, every single step
    assert m["rollout_1-10/energy_rate"] == 0.1  # only frame 1: by frame 2 it has added up to 1.6 %
    assert m["rollout_11-20/energy_rate"] == 0.0
    table = horizon_section(m)
    assert table.splitlines()[-1].startswith("| one step from the truth | 1.000")
