"""The kinematic readings of an observed window (``identify/starts.py``): on noise-free frames a pair
contact's time, mass ratio and e come back exact, even with one frame after it; kinks pin a contact
between two frames; the state at H of a disk hit in the last frame is its contact's outgoing line."""
import math

import numpy as np
import pytest

from pignn.identify import Observation
from pignn.identify.events import run_logged
from pignn.identify.starts import CONTACT_LINE, LINE, contact_guess, last_state, pair_readings, read_window

EXACT = 1e-9  # noise-free frames: round-off only


def observed(pos, vel, masses, radii, e, frames=10):
    p, v, contacts = run_logged(np.array(pos, float), np.array(vel, float), np.array(masses, float),
                                np.array(radii, float), e, None, 0.1, frames)
    return Observation(radii, p.tolist()), v, contacts


@pytest.mark.parametrize("apart", [1.1, 1.7, 2.75])  # contact at 0.12 s, 0.42 s, and 0.94 s (frame 10 the only one after)
def test_a_noise_free_oblique_contact_reads_exact_time_mass_ratio_and_e(apart):
    obs, _, contacts = observed([[0, 0], [apart, 0.3]], [[1.1, 0.1], [-0.9, 0.0]], [1.0, 2.7], [0.4, 0.5], 0.7)
    (contact,) = contacts
    (reading,) = pair_readings(obs)
    assert abs(reading.time - contact.time) < EXACT
    assert abs(reading.log_ratio - math.log(1.0 / 2.7)) < EXACT
    assert abs(reading.e - 0.7) < EXACT
    log_m, e = contact_guess(obs)
    assert abs(e - 0.7) < EXACT and abs((log_m[1] - log_m[0]) - math.log(2.7)) < 2e-3  # the weak density prior


def test_the_last_frame_contact_gives_the_outgoing_state_from_one_frame():
    obs, vel, contacts = observed([[0, 0], [2.75, 0.3]], [[1.1, 0.1], [-0.9, 0.0]], [1.0, 2.7], [0.4, 0.5], 0.7)
    assert 0.9 < contacts[0].time < 1.0  # between frames 9 and 10: frame 10 is the only one after it
    state = last_state(obs)
    assert state.source.tolist() == [CONTACT_LINE, CONTACT_LINE]
    assert np.abs(state.vel - vel[-1]).max() < EXACT
    assert np.abs(state.pos - np.array(obs.observed[-1])).max() < EXACT


def test_two_kinks_pin_a_contact_between_two_frames():
    obs, _, contacts = observed([[0, 0], [1.9, 0.2]], [[1.1, 0.0], [-0.9, 0.0]], [1.0, 2.0], [0.4, 0.5], 0.9)
    k = int(contacts[0].time / 0.1)  # the contact lies in (t_k, t_k+1)
    _, runs = read_window(obs)
    for body_runs in runs:
        assert [(int(r[0]), int(r[-1])) for r in body_runs] == [(0, k), (k + 1, 10)]
    assert last_state(obs).source.tolist() == [LINE, LINE]


def test_disks_that_touched_nothing_keep_their_lines():
    obs, vel, contacts = observed([[0, 0], [0, 3]], [[1.0, 0.0], [0.5, 0.5]], [1.0, 1.0], [0.3, 0.3], 1.0, frames=5)
    assert not contacts
    state = last_state(obs)
    assert state.source.tolist() == [LINE, LINE] and np.abs(state.vel - vel[-1]).max() < EXACT


def test_a_disk_hit_again_after_its_read_contact_does_not_get_that_contact_s_line():
    # 0 hits 1 at 0.85 s (read exactly), then 1 hits 2 at 0.95 s: frame 10 is off 1's outgoing line
    obs, vel, contacts = observed([[-0.575, 0], [1.5, 0], [2.45, 0.1]], [[1.5, 0], [0, 0], [0, 0]], [1.0, 1.0, 1.0],
                                  [0.4, 0.4, 0.4], 1.0)
    assert [(c.body, c.partner) for c in contacts] == [(0, 1), (1, 2)] and contacts[1].time > 0.9
    state = last_state(obs)
    assert state.source[0] == CONTACT_LINE and np.abs(state.vel[0] - vel[-1][0]).max() < EXACT
    assert state.source[1] != CONTACT_LINE


def test_an_exact_reading_misses_no_observed_frame():
    # density-1 masses (the gauge the reading's weak prior pulls to): the base reading is the truth, so
    # the engine run back from it lands on every observed frame (the misses the network reads)
    from pignn.identify.features import SLOTS, window_features

    radii = [0.4, 0.5]
    obs, _, contacts = observed([[0, 0], [1.7, 0.3]], [[1.1, 0.1], [-0.9, 0.0]], [r * r for r in radii], radii, 0.7)
    assert len(contacts) == 1
    misses = window_features(obs).node_vec[:, SLOTS:2 * SLOTS]  # in units of 0.01 m
    assert np.abs(misses).max() < 1e-6


@pytest.mark.parametrize("apart", [1.1, 2.75])  # contact at 0.12 s, and at 0.94 s with one frame after it
def test_the_law_state_with_the_true_masses_and_e_is_the_outgoing_state(apart):
    from pignn.identify.starts import law_state

    obs, vel, contacts = observed([[0, 0], [apart, 0.3]], [[1.1, 0.1], [-0.9, 0.0]], [1.0, 2.7], [0.4, 0.5], 0.7)
    law = law_state(obs, read_window(obs), pair_readings(obs), np.log([1.0, 2.7]), 0.7)
    assert law.known.all() and np.abs(law.vel - vel[-1]).max() < EXACT
    assert np.abs(law.pos - np.array(obs.observed[-1])).max() < EXACT
    assert np.allclose(law.since, 1.0 - contacts[0].time)
    wrong = law_state(obs, read_window(obs), pair_readings(obs), np.log([1.0, 1.0]), 0.7)  # a wrong mass ratio gives another state
    assert np.abs(wrong.vel - vel[-1]).max() > 0.1


def test_a_chain_gets_no_law_state_for_the_disk_hit_twice():
    obs, vel, contacts = observed([[-0.575, 0], [1.5, 0], [2.45, 0.1]], [[1.5, 0], [0, 0], [0, 0]], [1.0, 1.0, 1.0],
                                  [0.4, 0.4, 0.4], 1.0)
    from pignn.identify.starts import law_state

    law = law_state(obs, read_window(obs), pair_readings(obs), np.zeros(3), 1.0)
    assert not law.known[1]
    assert law.known[0] and np.abs(law.vel[0] - vel[-1][0]).max() < EXACT
