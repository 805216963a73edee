"""One way to make a module both ``python -m`` runnable and callable.

``pignn.simulate`` and ``pignn.identify`` are each a module that ``python -m`` runs *and* an API
function of DESIGN §7. Python gives a module no ``__call__``, so the module's class is swapped for a
subclass that forwards calls to the function. This helper is the only place such a swap is written:

    # at the bottom of pignn/identify/__init__.py
    make_callable(__name__, identify)

After it, ``import pignn.identify; pignn.identify(obs)`` and ``from pignn import identify;
identify(obs)`` both call the function, and the module's other names stay reachable.
"""
from __future__ import annotations

import functools
import sys
import types
from typing import Callable


def make_callable(module_name: str, function: Callable) -> types.ModuleType:
    """Give the already-imported module ``module_name`` a ``__call__`` that runs ``function``.

    Returns the module. Calling it twice with the same function is harmless; a module that is
    already callable through another function is refused, so that no name gets two meanings.
    """
    module = sys.modules[module_name]
    current = getattr(type(module), "_function", None)
    if current is not None and current is not function:
        raise TypeError(f"{module_name} is already callable as {current.__qualname__}")

    class CallableModule(types.ModuleType):
        _function = staticmethod(function)

        def __call__(self, *args, **kwargs):
            return function(*args, **kwargs)

    CallableModule.__call__ = functools.wraps(function)(CallableModule.__call__)
    CallableModule.__qualname__ = CallableModule.__name__ = f"CallableModule[{module_name}]"
    module.__class__ = CallableModule
    return module
