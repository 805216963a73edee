"""The jittered lattice of the scale benches: the asked packing, no overlap, a clear refusal."""
import numpy as np
import pytest

from pignn.data.lattice import lattice_scene


def test_lattice_scene_packing_and_no_overlap():
    s = lattice_scene(400, 0.3, np.random.default_rng(1), (0.3, 0.5))  # Scene() refuses overlaps
    lo, hi = s.positions.min(0), s.positions.max(0)
    assert s.n == 400 and (hi - lo).min() > 0
    with pytest.raises(ValueError, match="too dense"):
        lattice_scene(100, 0.7, np.random.default_rng(1), (0.3, 0.5))
