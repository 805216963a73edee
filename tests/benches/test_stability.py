"""The stability probe counts frames before a 1 % energy drift, tells a gain from a loss, counts spin
energy when the rollout has it, and never crashes on divergence."""
import pytest
import numpy as np

from pignn.benches.stability import rollout_energy, stable_frames, summary_line
from pignn.data.sampler import SamplerConfig, sample_scenes
from pignn.model.api import PretrainedModel
from pignn.model.simulator import LearnedSimulator
from pignn.physics.quantities import kinetic_energy
from pignn.physics.scene import Scene, Trajectory


def test_the_pure_prior_is_stable_and_a_broken_model_is_flagged():
    prior = LearnedSimulator(hidden=16, heads=2, layers=1, prior=True)  # correction starts at zero
    out = stable_frames(PretrainedModel.from_simulator(prior), frames=40, n_scenes=3, bodies=3, seed=0)
    assert out["min"] == 40 and out["never_drifted"] == 3 and out["diverged"] == 0
    broken = LearnedSimulator(hidden=16, heads=2, layers=1, prior=False)
    for p in broken.decoder.parameters():
        p.data.fill_(5.0)  # enormous impulses on every contact
    out = stable_frames(PretrainedModel.from_simulator(broken), frames=40, n_scenes=3, bodies=3, seed=0)
    assert out["min"] < 40


def test_box_share_puts_that_share_of_scenes_in_the_box():
    scenes = sample_scenes(SamplerConfig(box=(-5, -5, 5, 5), box_share=0.3), 400, seed=0)
    share = np.mean([s.box is not None for s in scenes])
    assert 0.24 < share < 0.36
    boxed = [s for s in scenes if s.box is not None]
    assert all(np.all(np.abs(s.positions) + s.radii[:, None] <= 5) for s in boxed)


class _ScaledModel:
    """A fake model: scene i keeps its positions and has velocities v(0) √f_i(k), so E(k) = f_i(k) E(0).

    With ``spin`` (a fraction s_i(k) per scene) the rollout also carries ω, chosen so that the rotational
    energy is s_i(k) times the scene's initial translational energy, shared equally by the bodies.
    """

    def __init__(self, factors, spin=None, held_from=None):
        self.factors, self.spin, self.held_from = factors, spin, held_from or {}

    def rollout(self, scenes, steps, all_spins=False):  # all_spins: its spins are always given
        k = np.arange(steps + 1)
        out = []
        for i, s in enumerate(scenes):
            vel = s.velocities[None] * np.sqrt(self.factors[i](k))[:, None, None]
            pos = np.repeat(s.positions[None], steps + 1, axis=0)
            pos[1:] += 1e-3 * k[1:, None, None]  # moving, so that only a diverged rollout's hold looks held
            omega = None
            if self.spin is not None:
                e_trans = kinetic_energy(s.velocities, s.masses)
                omega = np.sqrt(2 * self.spin[i](k)[:, None] * e_trans / (s.n * s.inertia))
            held = self.held_from.get(i)
            if held is not None:
                pos[held:], vel[held:] = pos[held - 1], vel[held - 1]
            out.append(Trajectory(pos, vel, diverged=held is not None, angular_velocities=omega))
        return out


def _bump(k):
    """Up 3 % by frame 10, then down to 10 % below E(0) at frame 20: a gain first, the largest loss later."""
    return np.where(k <= 10, 1 + 0.003 * k, 1.03 - 0.013 * (k - 10))


def test_drift_directions_counts_and_extremes():
    factors = [_bump, lambda k: 1 - 0.003 * k, lambda k: np.ones(len(k)), lambda k: 1 + 0.005 * np.sin(k),
               lambda k: 1 + 0.004 * k]
    out = stable_frames(_ScaledModel(factors), frames=20, n_scenes=5, bodies=3, seed=0)
    assert out["direction"] == ["up", "down", None, None, "up"]
    assert out["first_drift"] == [4, 4, 20, 20, 3]  # first k with |f(k) − 1| > 1 %
    assert (out["drifted_up"], out["drifted_down"], out["never_drifted"]) == (2, 1, 2)
    assert out["min"] == 3 and out["median"] == 4.0 and out["diverged"] == 0
    assert np.isclose(out["max_gain"], 0.08, rtol=0, atol=1e-12)  # scene 4 at frame 20
    assert np.isclose(out["max_loss"], 0.10, rtol=0, atol=1e-12)  # scene 0 at frame 20, after it drifted up
    for key in ("frames", "scenes", "bodies", "min", "median", "never_drifted", "diverged", "seconds"):
        assert key in out
    line = summary_line(out)
    assert "'drifted_up': 2" in line and "'drifted_down': 1" in line and "'never_drifted': 2" in line
    assert "'max_loss': '10 %'" in line and "direction" not in line


def test_a_rollout_held_after_diverging_before_any_drift_is_marked_diverged():
    model = _ScaledModel([lambda k: 1 + 0.0005 * k, lambda k: 1 + 0.002 * k], held_from={0: 8, 1: 15})
    out = stable_frames(model, frames=20, n_scenes=2, bodies=3, seed=0)
    assert out["first_drift"] == [8, 6] and out["direction"] == ["diverged", "up"]  # scene 1 drifted first
    assert (out["drifted_up"], out["drifted_down"], out["never_drifted"], out["diverged"]) == (1, 0, 0, 2)


def test_rotational_energy_is_counted_when_the_rollout_spins():
    """Translational energy turned into spin at a constant total is no drift; without ω it is a loss."""
    factors, spin = [lambda k: 1 - 0.004 * k], [lambda k: 0.004 * k]
    spun = stable_frames(_ScaledModel(factors, spin), frames=20, n_scenes=1, bodies=3, seed=0)
    assert spun["never_drifted"] == 1 and spun["direction"] == [None]
    assert spun["max_gain"] < 1e-12 and spun["max_loss"] < 1e-12
    smooth = stable_frames(_ScaledModel(factors), frames=20, n_scenes=1, bodies=3, seed=0)
    assert smooth["direction"] == ["down"] and smooth["first_drift"] == [3]
    assert np.isclose(smooth["max_loss"], 0.08, rtol=0, atol=1e-12)
    gained = stable_frames(_ScaledModel([lambda k: np.ones(len(k))], spin), frames=20, n_scenes=1, bodies=3, seed=0)
    assert gained["direction"] == ["up"] and np.isclose(gained["max_gain"], 0.08, rtol=0, atol=1e-12)


def test_rollout_energy_adds_half_i_omega_squared():
    scene = Scene([[0.0, 0.0], [3.0, 0.0]], [[1.0, 0.0], [0.0, -2.0]], [2.0, 1.0], [0.5, 1.0])
    vel = np.repeat(scene.velocities[None], 2, axis=0)
    spin = np.array([[0.0, 0.0], [4.0, -2.0]])  # rad/s
    e = rollout_energy(scene, Trajectory(np.zeros((2, 2, 2)), vel, angular_velocities=spin))
    e_trans = 0.5 * (2.0 * 1.0 + 1.0 * 4.0)
    e_rot = 0.5 * (0.5 * 2.0 * 0.25 * 16.0 + 0.5 * 1.0 * 1.0 * 4.0)  # ½ I ω², I = ½ m r²
    np.testing.assert_allclose(e, [e_trans, e_trans + e_rot], rtol=1e-15)
    assert np.allclose(rollout_energy(scene, Trajectory(np.zeros((2, 2, 2)), vel)), e_trans)


class _ExactModel:
    """The exact engine behind the model API: energy never rises from frame to frame."""

    def rollout(self, scenes, steps, all_spins=False):
        from pignn.physics.engines import simulate

        return simulate(scenes, steps, "exact")


class _Pumping(_ExactModel):
    """The exact frames with every velocity after frame 5 scaled by 1.5: a rise past RISE_TOL in each scene."""

    def rollout(self, scenes, steps, all_spins=False):
        trajs = super().rollout(scenes, steps)
        for t in trajs:
            t.velocities[6:] *= 1.5
        return trajs


def test_inelastic_aimed_scenes_count_the_frames_whose_energy_rose():
    from pignn.benches.stability import stable_frames

    exact = stable_frames(_ExactModel(), 30, 4, 5, 0, restitution=0.8, layout="aimed")
    assert exact["frame_rises"] == 0 and exact["layout"] == "aimed" and exact["restitution"] == 0.8
    assert exact["drifted_up"] == 0 and exact["drifted_down"] >= 1  # e = 0.8 loses energy at each contact
    assert stable_frames(_Pumping(), 30, 4, 5, 0, restitution=0.8, layout="aimed")["frame_rises"] == 4


def test_an_unknown_layout_is_refused():
    from pignn.benches.stability import stable_frames

    with pytest.raises(ValueError, match="layout must be one of box, aimed"):
        stable_frames(_ExactModel(), 5, 1, 2, 0, layout="ring")
