"""
A bounded request queue and its solver threads, off the executor thread (plumbing only).

The executor's subscription callback calls ``submit``, which never blocks: it returns False when
``max_queue`` requests are already waiting, and the caller answers ``busy`` at once. The solver
threads (one by default; one per solver process with ``solver_processes`` > 1) take requests in
arrival order and call ``handle(item)`` for each. The bound counts waiting requests, not those
being solved. Hand-written over ``queue.Queue`` because the bound changes at run time (the
``max_queue`` parameter) and ``stop`` must hand back what was still waiting or being solved, so
that the node can answer it.
"""

import collections
import threading
import time


class RequestWorker:
    """
    FIFO of pending requests served by ``threads`` daemon threads.

    Parameters
    ----------
    handle : callable
        ``handle(item)``, called on the solver thread; exceptions it raises are passed to
        ``on_error(item, exc)`` and never stop the thread.
    max_queue : int
        Most requests waiting at once (>= 1).
    on_error : callable, optional
        ``on_error(item, exc)``; default: ignore. Its own exceptions are swallowed.
    name : str
        Thread name (numbered when there are several).
    threads : int
        Solver threads (>= 1); ``handle`` may then run on several at once.

    """

    def __init__(self, handle, *, max_queue, on_error=None, name='formclosure_solver',
                 threads=1):
        self._handle = handle
        self._on_error = on_error or (lambda item, exc: None)
        self._max_queue = int(max_queue)
        self._items = collections.deque()
        self._current = []  # items being handled and not yet claimed for answering
        self._cond = threading.Condition()
        self._stopping = False
        count = max(1, int(threads))
        self._threads = [threading.Thread(target=self._run, daemon=True,
                                          name=name if count == 1 else f'{name}_{i}')
                         for i in range(count)]

    def start(self):
        """Start the solver threads."""
        for thread in self._threads:
            thread.start()
        return self

    def join(self, timeout=None):
        """Wait up to ``timeout`` seconds (in all) for the solver threads to end."""
        deadline = None if timeout is None else time.monotonic() + timeout
        for thread in self._threads:
            if threading.current_thread() is not thread:
                thread.join(None if deadline is None else max(0.0, deadline - time.monotonic()))

    def is_alive(self):
        """Return whether any solver thread is still running."""
        return any(thread.is_alive() for thread in self._threads)

    @property
    def max_queue(self):
        """Return the current bound on waiting requests."""
        return self._max_queue

    def set_max_queue(self, max_queue):
        """Change the bound; requests already waiting stay queued."""
        with self._cond:
            self._max_queue = int(max_queue)

    def pending(self):
        """Return the number of requests waiting (not counting those being solved)."""
        with self._cond:
            return len(self._items)

    def submit(self, item):
        """
        Queue ``item`` for the solver without blocking.

        Returns
        -------
        bool
            False when the queue is full or the worker is stopping (the caller answers busy).

        """
        with self._cond:
            if self._stopping or len(self._items) >= self._max_queue:
                return False
            self._items.append(item)
            self._cond.notify()
            return True

    def stop(self, timeout=5.0):
        """
        Stop taking requests, give those being solved ``timeout`` to finish, join the threads.

        Parameters
        ----------
        timeout : float
            Seconds to wait for the requests being solved (in all).

        Returns
        -------
        list
            Requests the caller must answer, in arrival order: those being solved that
            outlasted ``timeout`` (their handlers' later ``claim`` fails), then those waiting.

        """
        with self._cond:
            self._stopping = True
            left = list(self._items)
            self._items.clear()
            self._cond.notify_all()
        self.join(timeout)
        with self._cond:
            # still being solved: the caller answers them now, and the handlers' claims fail
            left[:0], self._current = self._current, []
        return left

    def claim(self, item):
        """
        Claim the right to answer ``item`` (call from ``handle`` before publishing its answer).

        Returns
        -------
        bool
            False when ``stop`` gave the item back to its caller (which answers it): the handler
            must then drop its answer, so that every request is answered exactly once.

        """
        with self._cond:
            for i, current in enumerate(self._current):
                if current is item:
                    del self._current[i]
                    return True
            return False

    def _next(self):
        with self._cond:
            while not self._items and not self._stopping:
                self._cond.wait()
            if self._stopping or not self._items:
                return None
            item = self._items.popleft()
            self._current.append(item)
            return item

    def _run(self):
        while True:
            item = self._next()
            if item is None:
                return
            try:
                self._handle(item)
            except Exception as exc:  # noqa: B902 - the thread must outlive any bad request
                try:
                    self._on_error(item, exc)
                except Exception:  # noqa: B902 - nor may a failing error handler stop it
                    pass
            self.claim(item)  # a handler that answered nothing releases the item here
