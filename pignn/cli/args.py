"""``key=value`` arguments and a one-line-error ``main`` for the non-Hydra CLIs (``simulate``, ``predict``,
``stability``).

    SPEC = {"scene": Path, "steps": positive_int, "engine": choice("exact", "pymunk")}

    @cli_main(prog="pignn.simulate")
    def main(argv):
        args = parse_kv(argv, SPEC, required={"scene"})
        ...

Bad input is a ``ValueError`` (or an ``OSError`` reading a file) anywhere in ``main``;
the wrapper shows it as ONE line on stderr, ``PROG: error: MESSAGE``, and exits
with status 2, without a traceback (DESIGN §7, STYLE item 7). Set
``PIGNN_TRACEBACK=1`` to see the traceback instead.
"""
from __future__ import annotations

import functools
import os
import sys
from typing import Callable, Iterable, Mapping

EXIT_BAD_INPUT = 2
PROGRESS_MIN_SCENES = 20  # below this a progress bar is noise

_WHAT = {int: "an integer", float: "a number"}


def parse_kv(argv: Iterable[str], spec: Mapping[str, Callable], required: Iterable[str] = ()) -> dict:
    """Parse ``key=value`` arguments; ``spec`` maps each key to a type or a converter.

    Returns only the keys that were given. An argument without ``=``, an unknown or
    repeated key, an empty value, a value the converter refuses, or a missing required
    key raise ``ValueError`` with a message naming the key.
    """
    values: dict = {}
    for arg in argv:
        key, sep, raw = arg.partition("=")
        if not sep or not key:
            raise ValueError(f"expected key=value, got {arg!r} (keys: {', '.join(spec)})")
        if key not in spec:
            raise ValueError(f"unknown key {key!r} (keys: {', '.join(spec)})")
        if key in values:
            raise ValueError(f"key {key!r} given twice")
        if raw == "":
            raise ValueError(f"key {key!r} has an empty value")
        convert = spec[key]
        try:
            values[key] = convert(raw)
        except (TypeError, ValueError) as err:
            reason = f"expected {_WHAT[convert]}" if convert in _WHAT else str(err)
            raise ValueError(f"{key}={raw}: {reason}") from None
    missing = sorted(set(required) - set(values))
    if missing:
        raise ValueError(f"missing required key {missing[0]!r} ({missing[0]}=...)")
    return values


def show_progress(count: int) -> bool:
    """Whether a CLI working through ``count`` scenes draws a progress bar (on a terminal only)."""
    return count >= PROGRESS_MIN_SCENES and sys.stderr.isatty()


def positive_int(raw: str) -> int:
    """A converter for counts (``steps=``, ``substeps=``): an integer > 0."""
    try:
        value = int(raw)
    except ValueError:
        raise ValueError("expected a positive integer") from None
    if value <= 0:
        raise ValueError(f"must be a positive integer, got {value}")
    return value


def boolean(raw: str) -> bool:
    """A converter for switches (``residual=false``): true or false."""
    if raw.lower() not in ("true", "false"):
        raise ValueError(f"expected true or false, got {raw!r}")
    return raw.lower() == "true"


def device(raw: str) -> str:
    """A converter for ``device=``: a torch device this machine has (cpu, cuda, cuda:1, ...)."""
    import torch  # only the CLIs that run a model take device=

    try:
        dev = torch.device(raw)
    except (RuntimeError, ValueError):
        raise ValueError("expected a torch device such as cpu, cuda or cuda:1") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError("no CUDA device on this machine")
    if dev.type == "cuda" and dev.index is not None and dev.index >= torch.cuda.device_count():
        raise ValueError(f"this machine has {torch.cuda.device_count()} CUDA device(s)")
    return raw


def choice(*options: str) -> Callable[[str], str]:
    """A converter that accepts one of ``options``."""
    def convert(raw: str) -> str:
        if raw not in options:
            raise ValueError(f"must be one of {', '.join(options)}")
        return raw
    return convert


def cli_main(fn: Callable | None = None, *, prog: str | None = None, usage: str | None = None):
    """Wrap ``fn(argv) -> int | None`` as a CLI ``main(argv=None)``.

    ``-h``/``--help`` prints ``usage`` (default: ``fn``'s module docstring) and exits 0;
    ``ValueError``/``OSError`` become one stderr line and exit status 2. Usable as
    ``@cli_main`` or ``@cli_main(prog=..., usage=...)``.
    """
    if fn is None:
        return functools.partial(cli_main, prog=prog, usage=usage)

    @functools.wraps(fn)
    def main(argv: Iterable[str] | None = None) -> int:
        argv = sys.argv[1:] if argv is None else list(argv)
        name = prog or _prog_name(fn)
        if any(a in ("-h", "--help") for a in argv):
            print((usage or _module_doc(fn) or f"usage: python -m {name} key=value ...").strip())
            sys.exit(0)
        try:
            return fn(argv) or 0
        except (ValueError, OSError) as err:
            if os.environ.get("PIGNN_TRACEBACK"):
                raise
            print(f"{name}: error: {one_line(err)}", file=sys.stderr)
            sys.exit(EXIT_BAD_INPUT)
        except KeyboardInterrupt:
            print(f"{name}: interrupted", file=sys.stderr)
            sys.exit(130)

    return main


def _prog_name(fn) -> str:
    # under `python -m pignn.simulate` the module is __main__; its spec still knows the real name
    spec = fn.__globals__.get("__spec__")
    return spec.name if spec is not None and spec.name else fn.__module__


def _module_doc(fn) -> str | None:
    return fn.__globals__.get("__doc__")


def one_line(err: BaseException) -> str:
    """An error as one line: an OSError as 'FILE: reason', anything else its message, whitespace folded."""
    if isinstance(err, OSError) and err.strerror:
        where = err.filename if err.filename is not None else ""
        text = f"{where}: {err.strerror}" if where else err.strerror
    else:
        text = str(err) or type(err).__name__
    return " ".join(text.split())
