"""The one CLI system: every entry point is a Hydra app over a config in ``conf/``.

Two kinds share it:

- **run-folder apps** (``train``, ``generate``, ``evaluate``, ``bench``, ``audit``): ``@hydra.main`` as
  Hydra gives it, writing into ``outputs/...``; :func:`one_line_errors` shows their bad input as one line;
- **key=value commands** (``simulate``, ``predict``, ``stability``, ``identify``, ``identify.evaluate``,
  ``export``, ``refit``):
  :func:`command` composes ``conf/cli/NAME.yaml``, which writes no run folder, no ``.hydra/`` and no log
  file and keeps the caller's folder (``conf/cli/no_run_folder.yaml``). Only the config's own keys are
  taken; ``???`` marks a required one.

Bad input is one line on stderr, ``PROG: error: MESSAGE``, and exit status 2, never a traceback (DESIGN §7,
STYLE item 7): a ``ValueError`` or ``OSError`` of the program, and for the commands also Hydra's own
errors (an unknown key, a malformed override). ``PIGNN_TRACEBACK=1`` shows the traceback instead.
"""
from __future__ import annotations

import contextlib
import functools
import os
import sys
from pathlib import Path
from typing import Callable, Iterable

from omegaconf import DictConfig, OmegaConf

EXIT_BAD_INPUT = 2
PROGRESS_MIN_SCENES = 20  # below this a progress bar is noise
CONF_DIR = Path(__file__).resolve().parents[1] / "conf"
_NOT_KEYS = ("defaults", "hydra")  # top-level entries of a config file that are not the command's keys


def run_dir() -> Path:
    from hydra.core.hydra_config import HydraConfig

    return Path(HydraConfig.get().runtime.output_dir)


def plain(cfg: DictConfig) -> dict:
    """Resolved plain containers: safe to pickle into checkpoints (DESIGN §10)."""
    return OmegaConf.to_container(cfg, resolve=True)


def one_line(err: BaseException) -> str:
    """An error as one line: an OSError as 'FILE: reason', an OmegaConf error as 'KEY: reason' (without
    the lines of detail it adds), anything else its message; whitespace folded."""
    from omegaconf.errors import OmegaConfBaseException

    if isinstance(err, OSError) and err.strerror:
        where = err.filename if err.filename is not None else ""
        text = f"{where}: {err.strerror}" if where else err.strerror
    elif isinstance(err, OmegaConfBaseException) and getattr(err, "full_key", None):
        text = f"{err.full_key}: {str(err).splitlines()[0]}"
    else:
        text = str(err) or type(err).__name__
    return " ".join(text.split())


def fail(prog: str, message: str):
    """Print ``PROG: error: MESSAGE`` on stderr and exit with :data:`EXIT_BAD_INPUT`."""
    print(f"{prog}: error: {message}", file=sys.stderr)
    sys.exit(EXIT_BAD_INPUT)


def show_progress(count: int) -> bool:
    """Whether a command working through ``count`` scenes draws a progress bar (on a terminal only)."""
    return count >= PROGRESS_MIN_SCENES and sys.stderr.isatty()


def one_line_errors(prog: str, errors: tuple = (ValueError,)):
    """Wrap a Hydra task so that ``errors`` become one line on stderr and exit status 2.

    Inside the task, before Hydra sees them: Hydra would print its own multi-line report and exit 1."""
    def wrap(fn):
        @functools.wraps(fn)
        def inner(*args, **kwargs):
            try:
                return fn(*args, **kwargs)
            except errors as err:
                if os.environ.get("PIGNN_TRACEBACK"):
                    raise
                fail(prog, one_line(err))
        return inner
    return wrap


def command(prog: str, config_name: str, usage: str) -> Callable:
    """Make ``task(args: dict)`` the key=value command ``main(argv=None) -> int`` over ``conf/cli/NAME.yaml``.

    ``args`` holds every key of the config, resolved (``None`` where not given); the task checks the
    values and raises ``ValueError`` for bad ones. ``-h``/``--help`` prints ``usage``. ``main`` returns 0
    (for ``sys.exit``); bad input exits 2 with one line (module docstring).
    """
    from omegaconf.errors import OmegaConfBaseException

    keys = command_keys(config_name)

    def wrap(task: Callable[[dict], None]) -> Callable:
        import hydra

        @hydra.main(version_base=None, config_path=str(CONF_DIR), config_name=f"cli/{config_name}")
        @one_line_errors(prog, (ValueError, OSError, OmegaConfBaseException))
        def hydra_task(cfg: DictConfig) -> None:
            task(_checked_keys(cfg, keys))

        @functools.wraps(task)
        def main(argv: Iterable[str] | None = None) -> int:
            argv = sys.argv[1:] if argv is None else [str(a) for a in argv]
            if "-h" in argv or "--help" in argv:
                print(usage.strip())
                return 0
            option = next((a for a in argv if a.startswith("-")), None)
            if option is not None:  # Hydra's own flags (-m, --cfg, ...) would sweep or print, not run
                fail(prog, f"unknown option {option!r}: arguments are key=value ({', '.join(keys)}); --help")
            try:
                with _hydra_raises(), _argv(prog, argv):
                    hydra_task()
            except Exception as err:  # raised by Hydra before the task ran: composing the config failed
                if os.environ.get("PIGNN_TRACEBACK") or not _from_hydra(err):
                    raise
                fail(prog, hydra_message(err, keys))
            except KeyboardInterrupt:
                print(f"{prog}: interrupted", file=sys.stderr)
                sys.exit(130)
            return 0

        return main

    return wrap


def command_keys(config_name: str) -> tuple[str, ...]:
    """The keys ``conf/cli/NAME.yaml`` gives its command, in the file's order."""
    cfg = OmegaConf.load(CONF_DIR / "cli" / f"{config_name}.yaml")
    return tuple(k for k in cfg if k not in _NOT_KEYS)


def _checked_keys(cfg: DictConfig, keys: tuple[str, ...]) -> dict:
    """The command's keys, resolved: an added key (``+colour=red``) or a required one left out is refused."""
    unknown = [k for k in cfg if k not in keys]
    if unknown:
        raise ValueError(f"unknown key {unknown[0]!r} (keys: {', '.join(keys)})")
    missing = [k for k in keys if k not in cfg or OmegaConf.is_missing(cfg, k)]
    if missing:
        raise ValueError(f"missing required key {missing[0]!r} ({missing[0]}=...)")
    return OmegaConf.to_container(cfg, resolve=True)


def hydra_message(err: Exception, keys: tuple[str, ...]) -> str:
    """One line for an error Hydra raised composing a command's config."""
    from hydra.errors import OverrideParseException
    from omegaconf.errors import ConfigAttributeError, ConfigKeyError

    cause = err.__cause__
    if isinstance(cause, (ConfigAttributeError, ConfigKeyError)) and cause.full_key:
        return f"unknown key {cause.full_key!r} (keys: {', '.join(keys)})"
    # Hydra's messages run over several lines, end in a link to its grammar and may suggest --multirun
    # (which a command refuses): keep what names the fault
    lines = [line.strip() for line in str(err).splitlines()
             if line.strip() and not line.startswith("See https:") and "--multirun" not in line]
    if isinstance(err, OverrideParseException):
        reason = "; ".join(line for line in lines if not line.startswith("Error parsing override"))
        return f"cannot read {err.override!r}: {reason} (arguments are key=value; keys: {', '.join(keys)})"
    return "; ".join(lines) or type(err).__name__


def _from_hydra(err: Exception) -> bool:
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    return isinstance(err, (HydraException, OmegaConfBaseException))


@contextlib.contextmanager
def _hydra_raises():
    """Hydra prints a failed composition over several lines and exits 1, unless HYDRA_FULL_ERROR asks it
    to raise: set it for the call, so that the command can show the error as one line."""
    before = os.environ.get("HYDRA_FULL_ERROR")
    os.environ["HYDRA_FULL_ERROR"] = "1"
    try:
        yield
    finally:
        if before is None:
            del os.environ["HYDRA_FULL_ERROR"]
        else:
            os.environ["HYDRA_FULL_ERROR"] = before


@contextlib.contextmanager
def _argv(prog: str, argv: list[str]):
    """``sys.argv`` as Hydra reads it, for the call: ``main(argv)`` runs in-process as from a shell."""
    before = sys.argv
    sys.argv = [prog, *argv]
    try:
        yield
    finally:
        sys.argv = before
