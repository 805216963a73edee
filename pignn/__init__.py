"""pignn: physics-informed graph neural networks for colliding 2D disks.

    from pignn import Scene, simulate, load_model
    scene = Scene.from_json("S.json")
    truth = simulate(scene, steps=50, engine="exact")    # engines: exact | solver | pymunk
    pred = load_model().rollout(scene, steps=50)         # the learned PI-GNN (approximate)
    est = identify(observation, steps=40)                # masses, e and a forecast from observed positions
"""
from .physics import Scene, Trajectory, simulate

__version__ = "0.2.0"
__all__ = ["Scene", "Trajectory", "simulate", "load_model", "identify", "__version__"]


def load_model(path=None, device="cpu"):
    """The shipped learned PI-GNN (``pignn/pretrained/pignn.ckpt``), or the checkpoint at ``path``.

    A model is learned and approximate: every contact's outcome comes from its network. For the
    exact answer use an engine, ``simulate(scene, engine="solver")`` (batched) or ``"exact"``."""
    from .model.checkpoint import load_model as _load

    return _load(path, device=device)


def __getattr__(name):
    # pignn.identify loads torch; import it on first use, not with the package
    if name == "identify":
        import importlib

        return importlib.import_module(".identify", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
