"""The glue every entry point shares: Hydra apps and commands (``hydra_app``), value checks (``values``),
and the one module that is also a function (``callable_module``)."""
