"""How the scale benches measure: torch threads for a block, forked children, resident memory.

A fresh forked process per measurement keeps one measurement's allocations out of the next; its
peak memory is read from ``/proc/self/status`` (Linux), the high-water mark reset first.
"""
from __future__ import annotations

import logging
import os
import pickle
from contextlib import contextmanager

import torch

log = logging.getLogger(__name__)


@contextmanager
def torch_threads(n: int):
    """torch.set_num_threads(n) for the block, restored after it whatever happens."""
    before = torch.get_num_threads()
    torch.set_num_threads(int(n))
    try:
        yield
    finally:
        torch.set_num_threads(before)


def memory_mb(key: str) -> float:
    """This process's ``/proc/self/status`` entry ``key`` (VmRSS, VmHWM, ...) in MB; NaN where there is none."""
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(key + ":"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def _reset_peak() -> float:
    """Reset this process's VmHWM to its current RSS; returns that RSS (MB)."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    except OSError:
        pass  # then VmHWM keeps the fork-time high-water mark and the growth reads low (never high)
    return memory_mb("VmRSS")


def in_child(fn):
    """Run ``fn()`` in a forked child and return its (picklable) result; exceptions come back raised.

    A fresh process per measurement keeps one measurement's allocations out of the next.
    """
    if not hasattr(os, "fork"):
        return fn()
    rd, wr = os.pipe()
    pid = os.fork()
    if pid == 0:  # child
        os.close(rd)
        try:
            payload = pickle.dumps(("ok", fn()))
        except BaseException as err:  # noqa: BLE001 - everything goes back to the parent
            payload = pickle.dumps(("error", f"{type(err).__name__}: {err}"))
        with os.fdopen(wr, "wb") as fh:
            fh.write(payload)
        os._exit(0)
    os.close(wr)
    with os.fdopen(rd, "rb") as fh:
        data = fh.read()
    os.waitpid(pid, 0)
    if not data:
        raise RuntimeError("scale bench: measurement process died (out of memory?)")
    status, value = pickle.loads(data)
    if status != "ok":
        raise RuntimeError(f"scale bench: measurement failed: {value}")
    return value


def _release_freed_memory() -> None:
    """Make glibc return every large block to the OS when it is freed (mmap above 128 KiB, a fixed
    threshold): a later measurement cannot then hide in memory an earlier one left in the heap."""
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6")
        libc.mallopt(-3, 128 * 1024)  # M_MMAP_THRESHOLD
        libc.mallopt(-1, 128 * 1024)  # M_TRIM_THRESHOLD
    except (OSError, AttributeError):
        pass


def peak_memory(run, warm) -> float:
    """Resident-memory growth (MB) of ``run()`` in a forked child, after ``warm()`` there.

    The child tells glibc to hand freed large blocks straight back (which slows allocation,
    so nothing is timed there); ``warm`` faults in code pages and lazy state first.
    """
    def work():
        _release_freed_memory()
        warm()
        base = _reset_peak()
        run()
        return max(memory_mb("VmHWM") - base, 0.0)

    try:
        return in_child(work)
    except RuntimeError as err:  # e.g. the child ran out of memory: say so, and go on timing
        log.warning("%s; peak memory not measured", err)
        return None
