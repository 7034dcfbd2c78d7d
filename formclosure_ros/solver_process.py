"""
Solver processes: ``documents.plan.plan`` in child processes, one request at a time each
(plumbing).

Why: the planner is numpy-bound on small arrays and holds the GIL, so a second solver thread
makes a burst slower (measured on examples/plan_cube.json: 98 requests/s with one thread, 83
with two); two processes on two cores served 190/s. Each ``SolverProcess`` is a spawned child
(no fork of a process running DDS threads) that imports only ``formclosure_core`` and keeps its
own mesh cache per set of limits. The parent sends ``(document, defaults, limits)`` over a pipe
and blocks on the answer; a child that dies (killed, crashed) makes ``plan`` raise
``SolverProcessDied`` and is started again for the next request. Children ignore SIGINT (a
Ctrl-C reaches the whole process group; the parent stops them) and are daemonic, so they never
outlive the node.

Nothing here imports rclpy: the child must not start ROS.
"""

import multiprocessing
import signal
import threading

from formclosure_core import DEFAULT_TOLERANCES, MeshCache
from formclosure_core.documents.plan import error_result, plan

MESH_CACHE_ENTRIES = 16  # object models kept (LRU), by the node and by each child


def new_mesh_cache(limits, tol=DEFAULT_TOLERANCES):
    """
    Return the solver's ``MeshCache`` (LRU, real path + size + mtime keys) for mesh limits.

    ``limits`` is ``PlannerSettings.mesh_limits()``: (allowed_mesh_dirs, max_mesh_bytes,
    max_mesh_faces). The node's in-thread solver and every child process build theirs here.
    """
    allowed_dirs, max_bytes, max_faces = limits
    return MeshCache(max_entries=MESH_CACHE_ENTRIES, allowed_dirs=list(allowed_dirs),
                     max_bytes=max_bytes, max_faces=max_faces, tol=tol)


class SolverProcessDied(RuntimeError):
    """The child process ended before answering."""


def _serve(conn):
    """Child main loop: answer each ``(document, defaults, limits)`` with a result document."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    caches = {}
    while True:
        try:
            document, defaults, limits = conn.recv()
        except (EOFError, OSError):
            return  # the parent closed the pipe or exited
        try:
            cache = caches.get(limits)
            if cache is None:
                cache = new_mesh_cache(limits)
                caches = {limits: cache}  # limits changed: the old models are not needed
            answer = plan(document, mesh_loader=cache.load, defaults=defaults)
        except Exception as exc:  # noqa: B902 - plan never raises; a child must answer anyway
            rid = document.get('request_id') if isinstance(document, dict) else ''
            answer = error_result(rid if isinstance(rid, str) else '', 'internal_error',
                                  f'solver process: {exc!r}')
        try:
            conn.send(answer)
        except (OSError, ValueError):
            return


class SolverProcess:
    """
    One spawned child process serving ``documents.plan.plan`` calls, one at a time.

    ``plan`` is called from one thread at a time (the node gives each solver thread its own
    process); ``close`` may be called from any thread, and makes a waiting ``plan`` raise
    ``SolverProcessDied``.
    """

    def __init__(self, name='formclosure_solver_process'):
        self._context = multiprocessing.get_context('spawn')
        self._name = name
        self._lock = threading.Lock()  # guards _process / _conn replacement
        self._closed = False
        self._broken = False  # the child failed a call: replace it before the next one
        self._process, self._conn = None, None
        self._start()

    def _replace(self):
        """Kill the current child (it may be exiting still) and start a new one (lock held)."""
        self._process.kill()
        self._process.join(1.0)
        self._conn.close()
        self._broken = False
        self._start()

    def _start(self):
        parent, child = self._context.Pipe()
        process = self._context.Process(target=_serve, args=(child,), name=self._name,
                                        daemon=True)
        process.start()
        child.close()
        self._process, self._conn = process, parent

    def plan(self, document, defaults, limits):
        """
        Return the child's result document for ``document``.

        Parameters
        ----------
        document : object
            The parsed request (any JSON value).
        defaults : dict
            ``documents.plan.plan``'s defaults.
        limits : tuple
            ``(allowed_mesh_dirs tuple, max_mesh_bytes, max_mesh_faces)`` of the mesh cache.

        Raises
        ------
        SolverProcessDied
            When the child ended (or was closed) before answering; a new one is started for the
            next call unless closed.

        """
        with self._lock:
            if self._closed:
                raise SolverProcessDied('the solver process is closed')
            if self._broken or not self._process.is_alive():
                self._replace()
            conn = self._conn
        try:
            conn.send((document, defaults, limits))
            return conn.recv()
        except (EOFError, OSError, ValueError) as exc:
            with self._lock:
                self._broken = True
            raise SolverProcessDied(f'the solver process ended before answering ({exc!r})')

    @property
    def pid(self):
        """Return the child's process id."""
        return self._process.pid

    def close(self, timeout=1.0):
        """Terminate the child and wait up to ``timeout`` s for it; idempotent."""
        with self._lock:
            self._closed = True
            process, conn = self._process, self._conn
        process.terminate()
        process.join(timeout)
        if process.is_alive():
            process.kill()
            process.join(timeout)
        conn.close()
