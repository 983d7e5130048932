"""A private network namespace holding only loopback, for the tests that start Ray.

Ray swaps 127.0.0.1 for the machine's own address wherever it finds one, and a Ray driver that has
once run inside such a namespace keeps process-wide state there: a later ray.init in the same test
worker, outside one, waits for its own head for ever. So every test that starts Ray runs inside one.
"""
import ctypes
import os
import subprocess
from contextlib import contextmanager

import pytest

CLONE_NEWNET = 0x40000000  # linux/sched.h


@contextmanager
def loopback_only(required: bool = True):
    """The block in a new network namespace holding only loopback, for this thread and the
    processes and threads it starts; then back to this thread's own namespace. Where no such
    namespace can be made the test is skipped, or (required=False) runs in this one: no cluster test
    can have run in this worker then either."""
    libc = ctypes.CDLL(None, use_errno=True)
    with open("/proc/thread-self/ns/net") as home:
        if libc.unshare(CLONE_NEWNET) != 0:
            if not required:
                yield
                return
            pytest.skip(f"no private network namespace here (unshare: {os.strerror(ctypes.get_errno())}), "
                        "and Ray would use the machine's address: the cluster tests keep to loopback")
        try:
            try:
                up = subprocess.run(["ip", "link", "set", "lo", "up"], capture_output=True, text=True)
            except FileNotFoundError:
                pytest.skip("no `ip` command (iproute2) to bring loopback up in a private network namespace")
            if up.returncode != 0:
                pytest.skip(f"cannot bring loopback up in the private network namespace: {up.stderr.strip()}")
            yield
        finally:
            if libc.setns(home.fileno(), CLONE_NEWNET) != 0:
                raise OSError(ctypes.get_errno(), "setns back to this thread's network namespace")
