"""The one helper that makes a module callable (issue 20), as pignn.identify uses it."""
import sys
import types

import pytest

import pignn
from pignn.cli.callable_module import make_callable


def test_pignn_identify_is_the_module_and_the_function():
    import pignn.identify as module
    from pignn import identify

    assert identify is module is pignn.identify
    assert callable(identify) and identify.Observation.__name__ == "Observation"
    with pytest.raises(ValueError, match="steps must be a positive integer"):
        identify({"radii": [1.0]}, steps=0)  # the call reaches pignn.identify.api.identify


def test_helper_forwards_calls_and_refuses_a_second_function():
    module = types.ModuleType("pignn_test_callable")
    module.x = 3
    sys.modules[module.__name__] = module
    try:
        def double(v):
            return 2 * v

        make_callable(module.__name__, double)
        assert module(21) == 42 and module.x == 3
        make_callable(module.__name__, double)  # again with the same function: harmless
        with pytest.raises(TypeError, match="already callable"):
            make_callable(module.__name__, lambda v: v)
    finally:
        del sys.modules[module.__name__]
