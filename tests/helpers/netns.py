"""A private network namespace holding only loopback, for the tests that start Ray.

Ray swaps 127.0.0.1 for the machine's own address wherever it finds one, so its tests run in a
namespace with loopback alone. One namespace serves every such test of a test process: Ray's gRPC
keeps threads for the whole process, which stay in the namespace they were started in, so a second
namespace (or the machine's own) would never reach a head started in the first: ray.init waits for
its GCS until it gives up. Each test enters the process's namespace, made by the first.
"""
import ctypes
import os
import subprocess
from contextlib import contextmanager

import pytest

CLONE_NEWNET = 0x40000000  # linux/sched.h
_private: dict[str, int] = {}  # "fd": this process's private namespace, once made


def _enter_private(libc) -> str | None:
    """Enter this process's private namespace (made and its loopback brought up on the first call);
    None, or why it cannot be."""
    if "fd" in _private:
        return None if libc.setns(_private["fd"], CLONE_NEWNET) == 0 else f"setns: {os.strerror(ctypes.get_errno())}"
    if libc.unshare(CLONE_NEWNET) != 0:
        return f"unshare: {os.strerror(ctypes.get_errno())}"
    try:
        up = subprocess.run(["ip", "link", "set", "lo", "up"], capture_output=True, text=True)
    except FileNotFoundError:
        return "no `ip` command (iproute2) to bring loopback up in it"
    if up.returncode != 0:
        return f"cannot bring loopback up in it: {up.stderr.strip()}"
    _private["fd"] = os.open("/proc/thread-self/ns/net", os.O_RDONLY)
    return None


@contextmanager
def loopback_only(required: bool = True):
    """The block in this process's loopback-only network namespace, for this thread and the
    processes and threads it starts; then back to this thread's own namespace. Where no such
    namespace can be made the test is skipped, or (required=False) runs in this one: no cluster test
    can have run in this process then either."""
    libc = ctypes.CDLL(None, use_errno=True)
    with open("/proc/thread-self/ns/net") as home:
        why = _enter_private(libc)
        if why is not None:
            if libc.setns(home.fileno(), CLONE_NEWNET) != 0:
                raise OSError(ctypes.get_errno(), "setns back to this thread's network namespace")
            if not required:
                yield
                return
            pytest.skip(f"no private network namespace here ({why}), and Ray would use the machine's "
                        "address: the cluster tests keep to loopback")
        try:
            yield
        finally:
            if libc.setns(home.fileno(), CLONE_NEWNET) != 0:
                raise OSError(ctypes.get_errno(), "setns back to this thread's network namespace")
