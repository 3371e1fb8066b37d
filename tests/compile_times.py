"""Seconds numba spends compiling each function, from numba's event API.

One home for the listener that the test plugin (``conftest.py``: the table of the most
expensive compilations at the end of a run) and the benchmarks' cold-compile children
(``benchmarks/hand.py --compile``, ``benchmarks/law_dispatch.py``) use. A compilation's
*own* time excludes the compilations nested in it (type inference compiles the callees).
No pytest here: the benchmarks import it by path in a child process of another tree.
"""

import os
import threading
import time


class CompileTimes:
    """``own[name]`` seconds and ``count[name]`` compilations per ``module.qualname``.

    ``clock`` is the timer (``time.perf_counter`` by default; ``time.thread_time`` for
    CPU seconds that the other jobs on the machine do not move). With the environment
    variable ``PIEZOLOOP_COMPILE_LOG`` set, each compilation appends one line (own
    seconds, function, argument types; read by ``benchmarks/cold_start.py --suite``).
    """

    def __init__(self, clock=time.perf_counter):
        self._clock = clock
        self._local = threading.local()
        self.own = {}
        self.count = {}
        self.workers = 0      # xdist workers whose tables were added (pytest_testnodedown)

    def _stack(self):
        if not hasattr(self._local, "stack"):
            self._local.stack = []
        return self._local.stack

    def on_start(self, event):
        self._stack().append([self._clock(), 0.0])

    def on_end(self, event):
        stack = self._stack()
        if not stack:
            return
        t0, nested = stack.pop()
        spent = self._clock() - t0
        if stack:
            stack[-1][1] += spent
        dispatcher = event.data.get("dispatcher")
        func = getattr(dispatcher, "py_func", None)
        name = (f"{func.__module__}.{func.__qualname__}" if func is not None
                else repr(dispatcher))
        self.own[name] = self.own.get(name, 0.0) + spent - nested
        self.count[name] = self.count.get(name, 0) + 1
        log = os.environ.get("PIEZOLOOP_COMPILE_LOG")
        if log:
            # how one physics compiled under two types is found (docs/architecture.md)
            args = event.data.get("args")
            with open(log, "a") as fh:
                fh.write(f"{spent - nested:.3f}\t{name}\t{args!r}\n")

    def register(self):
        """Listen to every numba compilation of this process from now on."""
        from numba.core import event
        listener = type("_Listener", (event.Listener,), {
            "on_start": lambda _, e: self.on_start(e),
            "on_end": lambda _, e: self.on_end(e)})()
        event.register("numba:compile", listener)
        return self
