"""Imported by a spawned worker when it unpickles its first task: logs its pid, then sleeps.

A SIGINT sent in that window reaches a worker that is importing, before any initializer has run.
Active only when JUMPOPT_TEST_IMPORT_LOG is set and the importing process is not JUMPOPT_TEST_PARENT.
"""
import os
import signal
import time

_LOG = os.environ.get("JUMPOPT_TEST_IMPORT_LOG")
if _LOG and os.environ.get("JUMPOPT_TEST_PARENT") != str(os.getpid()):
    with open(_LOG, "a") as fh:
        fh.write(f"{os.getpid()}\n")
    time.sleep(float(os.environ.get("JUMPOPT_TEST_IMPORT_SLEEP", "2")))


class SigintProbe:
    """Picklable callable: (item, pid, SIGINT blocked in this thread, SIGINT ignored)."""

    def __call__(self, item):
        blocked = signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, [])
        return item, os.getpid(), blocked, signal.getsignal(signal.SIGINT) == signal.SIG_IGN
