"""Rough disks in the sampler (data.friction, data.spin) and the rough suites of DESIGN §6; the smooth
scenes a seed gives, and the dataset hash of a default config, exactly as before."""
from __future__ import annotations

import hashlib
from dataclasses import replace

import numpy as np
import pytest
from omegaconf import OmegaConf

from pignn.data.dataset import config_hash, generator_config, sampler_config
from pignn.data.sampler import STREAMS, SamplerConfig, sample_scenes
from pignn.training.config import validate_config

from tests.conftest import CONF, compose

ROUGH_SUITES = ("rough_aimed", "rough_pileup_8", "rough_pileup_10", "rough_pileup_20", "rough_box")
MU = (0.05, 0.8)  # DESIGN §6 rough: μ U[0.05, 0.8], ω N(0, (2 rad/s)²), e = 1 for 40 % of scenes else U[0.5, 1]
SPIN_STD = 2.0  # rad/s
ELASTIC_SHARE = 0.4


def suites() -> dict:
    return OmegaConf.to_container(OmegaConf.load(CONF / "scene_suites" / "design.yaml"))


def suite_sampler(name: str, **changes) -> SamplerConfig:
    """A suite as its SamplerConfig (its own keys n_scenes, baseline_scenes and stream left out)."""
    spec = {k: tuple(v) if isinstance(v, list) else v for k, v in suites()[name].items()
            if k not in ("n_scenes", "baseline_scenes", "stream")}
    return SamplerConfig(**{**spec, **changes})


def digest(cfg: SamplerConfig, count: int, seed) -> str:
    h = hashlib.sha256()
    for s in sample_scenes(cfg, count, seed):
        for a in (s.positions, s.velocities, s.masses, s.radii, np.array([s.restitution])):
            h.update(np.ascontiguousarray(a, np.float64).tobytes())
    return h.hexdigest()[:16]


# read off the sampler at the commit before rough disks (d50a28a): the smooth streams must not move
SMOOTH_DIGESTS = {
    "default": (SamplerConfig(), 6, [0, 0], "684d19b305fdf752"),
    "aimed": (SamplerConfig(layout="aimed", restitution=(0.5, 1.0)), 4, [0, 7], "1415e0ba8ac1212e"),
    "pileup": (SamplerConfig(n_bodies=(8,), layout="pileup"), 3, 5, "329e1a165ab7ab5e"),
    "box": (SamplerConfig(n_bodies=(5,), box=(-5.0, -5.0, 5.0, 5.0), restitution=(0.5, 0.9)), 4, 3,
            "588eea999ae2d963"),
    "mixture": (SamplerConfig(mixture=((0.5, {"layout": "aimed"}), (0.5, {"restitution": (0.5, 1.0)}))), 4, 1,
                "8463e82cc2d8f761"),
}
# config_hash of the default and paper data configs without the engine version (which hashes the
# sampler's source, so any edit of it moves the folder name), read off at the same commit
GENERATOR_HASHES = {(): "95693b4d2597", ("data=paper",): "bcca7c304438"}


@pytest.mark.parametrize("name", sorted(SMOOTH_DIGESTS))
def test_smooth_scenes_of_a_seed_are_bit_for_bit_those_before_rough_disks(name):
    cfg, count, seed, expected = SMOOTH_DIGESTS[name]
    assert not cfg.rough and cfg.friction is None and cfg.spin == 0.0
    assert digest(cfg, count, seed) == expected
    assert not any(s.is_rough for s in sample_scenes(cfg, count, seed))
    for smooth in (dict(friction=0.0), dict(friction=(0.0, 0.0)), dict(friction=None, spin=0)):
        assert digest(replace(cfg, **smooth), count, seed) == expected


@pytest.mark.parametrize("overrides", [(), ("data=paper",)])
def test_default_data_configs_keep_their_generator_hash(overrides):
    data = compose(list(overrides))["data"]
    assert data["friction"] is None and data["spin"] == 0.0
    gen = generator_config(data)
    assert "friction" not in gen and "spin" not in gen
    gen.pop("engine_version")
    assert config_hash(gen) == GENERATOR_HASHES[tuple(overrides)]


def test_rough_data_keys_reach_the_sampler_and_the_hash():
    data = compose(["data.friction=[0.05,0.8]", "data.spin=2.0"])["data"]
    gen = generator_config(data)
    assert gen["friction"] == [0.05, 0.8] and gen["spin"] == 2.0
    assert config_hash(gen) != config_hash(generator_config(compose()["data"]))
    cfg = sampler_config(gen, "train")
    assert cfg.friction == MU and cfg.spin == SPIN_STD and cfg.rough


def test_rough_scenes_draw_mu_spin_and_the_restitution_mixture_of_design():
    scenes = sample_scenes(suite_sampler("rough_aimed"), 400, [0, 21])
    mu = np.array([s.friction for s in scenes])
    omega = np.concatenate([s.angular_velocities for s in scenes])
    e = np.array([s.restitution for s in scenes])
    assert all(s.is_rough and s.source == "sampler:aimed" for s in scenes)
    assert np.all((MU[0] <= mu) & (mu <= MU[1])) and mu.mean() == pytest.approx(np.mean(MU), abs=0.05)
    # ~1,400 disks: the std of a normal's sample std is 2 / √2800 ≈ 0.04 rad/s
    assert omega.std() == pytest.approx(SPIN_STD, abs=0.2) and abs(omega.mean()) < 0.2
    # 400 scenes: the share's standard error is √(0.24 / 400) ≈ 0.025
    assert np.mean(e == 1.0) == pytest.approx(ELASTIC_SHARE, abs=0.1)
    assert np.all((0.5 <= e) & (e <= 1.0)) and np.mean(e[e < 1]) == pytest.approx(0.75, abs=0.05)


def test_a_rough_scene_is_the_smooth_scene_of_its_stream_plus_mu_and_spin():
    """μ and ω are drawn after everything else: the geometry, masses and e are the smooth draw's."""
    smooth_cfg = SamplerConfig(layout="aimed", restitution=(0.5, 1.0))
    rough_cfg = replace(smooth_cfg, friction=MU, spin=SPIN_STD)
    for a, b in zip(sample_scenes(smooth_cfg, 8, [3, 21]), sample_scenes(rough_cfg, 8, [3, 21])):
        for field in ("positions", "velocities", "masses", "radii"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
        assert a.restitution == b.restitution and not a.is_rough and b.is_rough
    spin_only = sample_scenes(replace(smooth_cfg, spin=1.0), 4, 0)
    assert all(s.friction == 0.0 and np.any(s.angular_velocities != 0) for s in spin_only)
    fixed = sample_scenes(replace(smooth_cfg, friction=0.3), 4, 0)  # one number: that μ for every scene
    assert all(s.friction == 0.3 and not np.any(s.angular_velocities) for s in fixed)


def test_the_same_seed_gives_the_same_rough_scenes():
    cfg = suite_sampler("rough_pileup_8")
    a, b, other = (sample_scenes(cfg, 5, seed) for seed in ([0, 22], [0, 22], [1, 22]))
    for x, y in zip(a, b):
        for field in ("positions", "velocities", "masses", "radii", "angular_velocities"):
            np.testing.assert_array_equal(getattr(x, field), getattr(y, field))
        assert (x.friction, x.restitution) == (y.friction, y.restitution)
    assert not np.array_equal(a[0].angular_velocities, other[0].angular_velocities)


def test_rough_suites_follow_design_and_draw_from_streams_of_their_own():
    table = suites()
    streams = [table[name]["stream"] for name in ROUGH_SUITES]
    assert len(set(streams)) == len(streams)
    assert not set(streams) & set(STREAMS.values())  # the splits, the probes and evaluate's 7
    assert not any("stream" in suite for name, suite in table.items() if name not in ROUGH_SUITES)
    counts = {"rough_aimed": (2, 3, 4, 5), "rough_pileup_8": (8,), "rough_pileup_10": (10,),
              "rough_pileup_20": (20,), "rough_box": (5,)}
    for name in ROUGH_SUITES:
        cfg = suite_sampler(name)
        assert cfg.layout == "aimed" and cfg.friction == MU and cfg.spin == SPIN_STD
        assert cfg.n_bodies == counts[name] and cfg.box == ((-5.0, -5.0, 5.0, 5.0) if name == "rough_box" else None)
        shares = {c[1]["restitution"]: c[0] for c in cfg.mixture}
        assert shares == {(1.0, 1.0): ELASTIC_SHARE, (0.5, 1.0): 1 - ELASTIC_SHARE}
    box = sample_scenes(suite_sampler("rough_box"), 3, [0, table["rough_box"]["stream"]])
    assert all(s.box == (-5.0, -5.0, 5.0, 5.0) and s.n == 5 and s.is_rough for s in box)


def test_mixture_components_in_their_yaml_form_equal_the_pair_form():
    pair = SamplerConfig(mixture=((0.4, {"restitution": (1.0, 1.0)}), (0.6, {"restitution": (0.5, 1.0)})))
    yaml = SamplerConfig(mixture=({"share": 0.4, "restitution": [1.0, 1.0]}, {"share": 0.6, "restitution": [0.5, 1.0]}))
    assert pair.mixture == yaml.mixture
    with pytest.raises(ValueError, match="'share'"):
        SamplerConfig(mixture=({"restitution": [1.0, 1.0]},))


@pytest.mark.parametrize("bad, message", [({"friction": (-0.1, 0.5)}, "'friction'"),
                                          ({"friction": (0.8, 0.05)}, "'friction'"),
                                          ({"friction": -0.2}, "'friction'"),
                                          ({"friction": "rough"}, "'friction'"),
                                          ({"spin": -1.0}, "'spin'"),
                                          ({"spin": float("nan")}, "'spin'")])
def test_sampler_rejects_bad_rough_values_naming_the_field(bad, message):
    with pytest.raises(ValueError, match=message):
        SamplerConfig(**bad)


@pytest.mark.parametrize("override, key", [("data.friction=[-0.1,0.5]", "data.friction"),
                                           ("data.friction=[0.8,0.05]", "data.friction"),
                                           ("data.friction=-0.3", "data.friction"),
                                           ("data.spin=-1.0", "data.spin")])
def test_bad_rough_config_names_its_key(override, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        validate_config(compose([override]))


def test_rough_config_values_are_valid():
    validate_config(compose(["data.friction=[0.05,0.8]", "data.spin=2.0"]))
    validate_config(compose(["data.friction=0.3"]))
