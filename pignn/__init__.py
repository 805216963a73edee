"""pignn: physics-informed graph neural networks for colliding 2D disks.

    from pignn import Scene, simulate, load_model
    scene = Scene.from_json("S.json")
    truth = simulate(scene, steps=50, engine="exact")
    pred = load_model().rollout(scene, steps=50)
"""
from .physics import Scene, Trajectory, simulate

__version__ = "0.1.0"
__all__ = ["Scene", "Trajectory", "simulate", "load_model", "__version__"]


def load_model(path=None, device="cpu"):
    """The shipped pretrained model, or the checkpoint at ``path`` (a ``.ckpt`` file)."""
    from .model.checkpoint import load_model as _load

    return _load(path, device=device)
