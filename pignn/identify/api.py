"""``pignn.identify(observation, steps=40, method="learned")``: the Python API of DESIGN §7."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

from .config import load
from .estimate import Estimate, from_fit
from .fit import fit
from .observation import Observation, read_observations

METHODS = ("learned", "fit")  # the first is the default
BATCH = 256  # windows per network pass: bounds memory on a long .jsonl, costs nothing in speed


def identify(observation, steps: int = 40, method: str = "learned", progress: bool = False,
             checkpoint=None, refine: int = 0, rotations: int | None = None, **fit_settings
             ) -> Estimate | list[Estimate]:
    """Masses, restitution and a forecast of ``steps`` frames from observed positions.

    ``observation``: an :class:`Observation`, a dict in the file format, a ``.json``/``.jsonl``
    path, or a list of these (then a list of estimates comes back, in order). ``method="learned"``
    (the default) reads the window with the network of ``checkpoint`` (default: the shipped
    ``pretrained/identify.ckpt``), each pass averaged over ``rotations`` turns of the window (default:
    ``learned.rotations`` of ``conf/identify.yaml``), then ``refine`` Levenberg–Marquardt iterations
    from its guess (0: none). ``method="fit"`` runs the full fit. ``fit_settings`` override the fit's budget of
    ``conf/identify.yaml`` (``screen``, ``starts``, ``iterations``, ``tol``, ``seed``).
    Bad input raises ``ValueError`` naming the source, the frame or body and the field.
    """
    if isinstance(steps, bool) or not isinstance(steps, int) or steps <= 0:
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if isinstance(refine, bool) or not isinstance(refine, int) or refine < 0:
        raise ValueError(f"refine must be a non-negative integer, got {refine!r}")
    if rotations is not None and (isinstance(rotations, bool) or not isinstance(rotations, int) or rotations < 1):
        raise ValueError(f"rotations must be a positive integer, got {rotations!r}")
    if method == "fit" and (refine or checkpoint is not None or rotations is not None):
        raise ValueError("refine=, rotations= and checkpoint= belong to method=learned "
                         "(method=fit starts from its own screen)")
    budget = sorted(set(fit_settings) & {"screen", "starts", "iterations"})
    if method == "learned" and budget:
        raise ValueError(f"{budget[0]}= is the budget of method=fit (method=learned: refine=K iterations)")
    cfg = load("fit", **fit_settings)
    single = not isinstance(observation, (list, tuple)) and not _is_jsonl(observation)
    observations = _observations(observation)  # every input checked before any fit runs
    from tqdm import tqdm

    if method == "learned":
        from .learned import learned_estimates, load_identifier

        net = load_identifier(checkpoint)  # a bad checkpoint is refused before any window is read
        estimates = [est for k in tqdm(range(0, len(observations), BATCH), unit="batch", disable=not progress)
                     for est in learned_estimates(observations[k:k + BATCH], steps, refine_iterations=refine,
                                                  net=net, tol=cfg.tol, rotations=rotations)]
    else:
        estimates = [from_fit(obs, fit(obs, cfg), steps)
                     for obs in tqdm(observations, unit="scene", disable=not progress)]
    return estimates[0] if single else estimates


def _is_jsonl(x) -> bool:
    return isinstance(x, (str, Path)) and Path(x).suffix == ".jsonl"


def _observations(x) -> list[Observation]:
    if isinstance(x, Observation):
        return [x]
    if isinstance(x, dict):
        return [Observation.from_dict(x)]
    if isinstance(x, (str, Path)):
        return read_observations(x)
    if isinstance(x, Sequence) and not isinstance(x, (str, bytes)):
        return [obs for item in x for obs in _observations(item)]
    raise ValueError(f"identify: expected an Observation, a dict, a path or a list of them, got {type(x).__name__}")
