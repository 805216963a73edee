"""SimulatorSpec: the model's keys once, its defaults the package's YAML, and the split forward."""
import dataclasses

import pytest
import torch

from pignn import Scene
from pignn.model.api import state_from_scenes
from pignn.model.checkpoint import simulator_from_config
from pignn.model.event_simulator import EventSimulator
from pignn.model.simulator import LearnedSimulator
from pignn.model.spec import SimulatorSpec
from tests.conftest import TINY, compose


def test_the_default_spec_is_the_default_run_config():
    assert SimulatorSpec.default() == SimulatorSpec.from_run_config(compose())
    assert not any(f.default is not dataclasses.MISSING for f in dataclasses.fields(SimulatorSpec))  # no second copy


def test_a_run_config_builds_the_simulator_it_names():
    cfg = compose(TINY)
    sim = simulator_from_config(cfg)
    assert isinstance(sim, EventSimulator) and sim.spec.hidden == 16 and sim.spec.kinematics == "events"
    frame = simulator_from_config(compose(TINY + ["model.kinematics=frame"]))
    assert type(frame) is LearnedSimulator and frame.spec == dataclasses.replace(sim.spec, kinematics="frame")


def test_keywords_change_the_package_defaults_and_a_missing_key_is_named():
    sim = LearnedSimulator(hidden=16, heads=2, layers=1)
    assert sim.spec == dataclasses.replace(SimulatorSpec.default(), hidden=16, heads=2, layers=1, kinematics="frame")
    with pytest.raises(TypeError):
        LearnedSimulator(hiden=16)
    cfg = compose(TINY)
    del cfg["graph"]["contact_margin"]
    with pytest.raises(ValueError, match="graph.contact_margin is missing"):
        SimulatorSpec.from_run_config(cfg)


def test_forward_is_preprocess_network_postprocess():
    state = state_from_scenes([Scene(positions=[[-1.0, 0.0], [1.0, 0.05]], velocities=[[9.0, 0.0], [-9.0, 0.0]],
                                     masses=[1.0, 2.0], radii=[0.5, 0.5])])
    sim = LearnedSimulator(hidden=16, heads=2, layers=1).eval()
    with torch.no_grad():
        whole = sim(state)
        g = sim.preprocess(state)
        assert not g.empty  # the two disks touch within the frame: the network runs
        parts = sim.postprocess(state, g, sim.process(g))
    assert torch.equal(whole.pos, parts.pos) and torch.equal(whole.vel, parts.vel)
