"""Shares of NumPy work run at once, each but the first in a forked copy of this process.

The NumPy rating kernel advances all its profiles in lockstep, some 40 small NumPy calls a
step.  Threads gain it little: two of them hand the GIL to each other at every call, and ran
only 1.2 times as fast as one, where two processes ran 1.9 times as fast (docs/performance.md,
"The NumPy kernel on two cores").  A forked child sees the parent's arrays as they are (copy
on write: nothing is copied up front), computes its share with NumPy alone and leaves the
result in memory shared with the parent.  It never touches Qt, GDAL or Python's exit
handlers: it ends with os._exit.  Linux only: Windows has no fork, and on macOS a forked
child of a process with threads may crash in system libraries; callers use threads there.
"""
import gc
import mmap
import os
import re
import select
import signal
import sys
import threading
import warnings

import numpy as np

# "0" in the environment: never fork (the callers use threads instead).
VARIABLE = "TERRAIN_SKETCH_FORK"
# How often a parent waiting for its children reports progress (and so sees a cancel).
POLL_SECONDS = 0.05
# Signals whose handlers (QGIS's crash handler among them: qgis/src/app/main.cpp) a child
# must not run.
_DEFAULT_SIGNALS = ("SIGSEGV", "SIGBUS", "SIGFPE", "SIGILL", "SIGABRT", "SIGTERM", "SIGINT",
                    "SIGQUIT", "SIGSYS", "SIGTRAP", "SIGXCPU", "SIGXFSZ")
# The byte a child writes once its share is in shared memory: its exit status may be lost
# (SIGCHLD ignored, or another handler reaping it), this byte is not.
_DONE = b"1"
# Held from making a child's pipe until the parent has closed the child's end of it: a fork
# on another thread in between would give that child this one's end, and this one's end of
# file would wait for both.
_FORKING = threading.Lock()


def available():
    """Whether shares can run in forked processes here."""
    return (sys.platform.startswith("linux") and hasattr(os, "fork")
            and os.environ.get(VARIABLE, "").strip() != "0")


def run(shares, report):
    """Run ``shares``, a list of (shape, work): work(progress) returns a float64 array of
    that shape, calling progress(fraction of its share) now and then.

    The first share runs on this thread, each other one in a forked child at the same time.
    report(fraction of all the shares) is called on this thread only; when it raises (a
    cancel) the children are killed and the exception propagates.  A share whose child
    cannot be forked or fails (whatever the reason: it has no way to say) is run again on
    this thread, so its error, if it is one, is raised here.  Returns the shares' arrays, in
    order.
    """
    fractions = np.frombuffer(mmap.mmap(-1, 8 * len(shares)), dtype=np.float64)

    def progress_of(i):
        def progress(fraction):
            fractions[i] = fraction
            report(float(fractions.mean()))
        return progress

    children = []
    try:
        for i, (shape, work) in enumerate(shares[1:], 1):
            children.append(_fork(i, shape, work, fractions))
        results = [shares[0][1](progress_of(0))]
        fractions[0] = 1.0
        for child in children:
            results.append(child and child.wait(lambda: report(float(fractions.mean()))))
        for i, (result, (_, work)) in enumerate(zip(results, shares)):
            if result is None:
                results[i] = work(progress_of(i))
        return results
    finally:
        for child in children:
            if child is not None:
                child.kill()  # never raises: every child is reaped


class _Child:
    """A forked child computing one share into ``memory``; ``done`` is the read end of a
    pipe that only the child holds open for writing, so it reads as ended once the child has
    exited, however it did, having written _DONE if its share is in ``memory``."""

    def __init__(self, pid, done, memory, shape):
        self.pid, self.done, self.memory, self.shape = pid, done, memory, shape

    def wait(self, report):
        """The share's array, or None if the child failed; report() is called every
        POLL_SECONDS while it runs."""
        poll = select.poll()  # not select.select: it cannot wait on descriptors from 1024
        poll.register(self.done, select.POLLIN | select.POLLHUP)
        while not poll.poll(int(POLL_SECONDS * 1000)):
            report()
        said = b""
        while True:
            data = os.read(self.done, 4096)
            if not data:
                break
            said += data
        self.kill()
        if said != _DONE:
            return None
        return np.frombuffer(self.memory, dtype=np.float64,
                             count=int(np.prod(self.shape))).reshape(self.shape)

    def kill(self):
        """Kill the child (if it still runs), reap it and close the pipe; never raises."""
        if self.pid is not None:
            pid, self.pid = self.pid, None
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            try:
                os.waitpid(pid, 0)
            except ChildProcessError:  # reaped already (SIGCHLD ignored, another handler)
                pass
        if self.done is not None:
            os.close(self.done)
            self.done = None


def _fork(i, shape, work, fractions):
    """A _Child running share i, or None if this process cannot fork now."""
    cells = int(np.prod(shape))
    with _FORKING:
        try:
            memory = mmap.mmap(-1, max(8, 8 * cells))  # anonymous and shared
            done, finished = os.pipe()
        except OSError:  # no memory, too many open files: the share runs here
            return None
        try:
            # Python 3.12 and later warn that a child of a process with threads may deadlock
            # on a lock another thread held: this child takes none (NumPy only).  A filter
            # of its own (warnings.catch_warnings would swap the filters of every thread).
            warnings.filterwarnings("ignore", message=r".*fork\(\)", category=DeprecationWarning,
                                    module=re.escape(__name__))
            pid = os.fork()
        except OSError:  # no memory or too many processes: the share runs here
            os.close(done)
            os.close(finished)
            return None
        if pid == 0:
            try:
                gc.disable()  # a collection would write to, and so copy, every page of objects
                # No warning may reach QGIS's handler (it logs through Qt, whose locks another
                # thread of the parent may have held at the fork).
                warnings.simplefilter("ignore")
                for name in _DEFAULT_SIGNALS:
                    if hasattr(signal, name):
                        signal.signal(getattr(signal, name), signal.SIG_DFL)
                os.close(done)

                def progress(fraction):
                    fractions[i] = fraction

                result = work(progress)
                np.frombuffer(memory, dtype=np.float64, count=cells).reshape(shape)[...] = result
                os.write(finished, _DONE)
            finally:
                os._exit(0)
        os.close(finished)
    return _Child(pid, done, memory, shape)
