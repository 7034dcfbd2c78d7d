"""
A bounded request queue and one solver thread, off the executor thread (plumbing only).

The executor's subscription callback calls ``submit``, which never blocks: it returns False when
``max_queue`` requests are already waiting, and the caller answers ``busy`` at once. The solver
thread takes requests in arrival order and calls ``handle(item)`` for each, one at a time. The
bound counts waiting requests, not the one being solved. Hand-written over ``queue.Queue``
because the bound changes at run time (the ``max_queue`` parameter) and ``stop`` must hand back
what was still waiting so that the node can answer it.
"""

import collections
import threading


class RequestWorker:
    """
    FIFO of pending requests served by one daemon thread.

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
        Thread name.

    """

    def __init__(self, handle, *, max_queue, on_error=None, name='formclosure_solver'):
        self._handle = handle
        self._on_error = on_error or (lambda item, exc: None)
        self._max_queue = int(max_queue)
        self._items = collections.deque()
        self._current = None  # the item being handled and not yet claimed for answering
        self._cond = threading.Condition()
        self._stopping = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self):
        """Start the solver thread."""
        self._thread.start()
        return self

    @property
    def max_queue(self):
        """Return the current bound on waiting requests."""
        return self._max_queue

    def set_max_queue(self, max_queue):
        """Change the bound; requests already waiting stay queued."""
        with self._cond:
            self._max_queue = int(max_queue)

    def pending(self):
        """Return the number of requests waiting (not counting the one being solved)."""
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
        Stop taking requests, give the current one ``timeout`` to finish, and join the thread.

        Parameters
        ----------
        timeout : float
            Seconds to wait for the request being solved.

        Returns
        -------
        list
            Requests the caller must answer, in arrival order: the one being solved when it
            outlasted ``timeout`` (its handler's later ``claim`` fails), then those waiting.

        """
        with self._cond:
            self._stopping = True
            left = list(self._items)
            self._items.clear()
            self._cond.notify_all()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout)
        with self._cond:
            if self._current is not None:  # still being solved: the caller answers it now
                left.insert(0, self._current)
                self._current = None  # so that the handler's later ``claim`` fails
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
            if self._current is item:
                self._current = None
                return True
            return False

    def _next(self):
        with self._cond:
            while not self._items and not self._stopping:
                self._cond.wait()
            self._current = self._items.popleft() if self._items else None
            return self._current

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
