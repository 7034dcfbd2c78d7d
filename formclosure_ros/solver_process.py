"""
Solver processes: ``documents.plan.plan`` in child processes, one request at a time each
(plumbing).

Why: the planner is numpy-bound on small arrays and holds the GIL, so a second solver thread
makes a burst slower (measured on examples/plan_cube.json: 98 requests/s with one thread, 83
with two); two processes on two cores served 190/s. Each ``SolverProcess`` is a spawned child
(no fork of a process running DDS threads) that imports only ``formclosure_core`` and keeps its
own mesh cache per set of limits. The parent sends ``(document, defaults, limits)`` over a pipe
and waits for the answer; a child that dies (killed, crashed) makes ``plan`` raise
``SolverProcessDied`` and is started again for the next request. Children ignore SIGINT (a
Ctrl-C reaches the whole process group; the parent stops them) and are daemonic, so they never
outlive the node.

Deadlines: given ``grace_s``, ``plan`` waits at most the request's time budget
(``solve_budget``) plus ``grace_s`` for the answer. A child past it (stuck in native code:
Qhull, HiGHS, manifold3d) gets SIGTERM, then SIGKILL after ``TERMINATE_WAIT_S``, is reaped and
its pipe closed; a new child is started at once and ``plan`` raises ``SolverOverran``. The
clock starts when the child is serving: a new child first reports that its imports are done
(within ``START_TIMEOUT_S``), so its start-up never counts against a request.

Nothing here imports rclpy: the child must not start ROS.
"""

import multiprocessing
import os
import signal
import threading
import time

from formclosure_core import DEFAULT_TOLERANCES, FIELD_RANGES, MeshCache
from formclosure_core.documents.plan import BUILTIN_DEFAULTS, error_result, plan

START_TIMEOUT_S = 60.0   # a new child must report ready (imports done; about 1.6 s here) by then
TERMINATE_WAIT_S = 0.5   # after SIGTERM, before SIGKILL
KILL_WAIT_S = 5.0        # after SIGKILL, for the kernel to end the child (then it is reaped)
# Test-only hook (test/test_solver_deadline.py), never set outside tests: a child whose
# environment names a request_id here hangs on that request as a solve stuck in native code
# would, ignoring SIGTERM, so that the deadline and the SIGKILL escalation can be tested.
TEST_HANG_ENV = 'FORMCLOSURE_TEST_HANG_ON'
_READY = 'ready'  # a new child's first message: its imports are done, the clock may start


def new_mesh_cache(limits, tol=DEFAULT_TOLERANCES):
    """
    Return the solver's ``MeshCache`` (LRU, real path + size + mtime keys) for mesh limits.

    ``limits`` is ``PlannerSettings.mesh_limits()``: (allowed_mesh_dirs, max_mesh_bytes,
    max_mesh_faces, mesh_cache_bytes). The node's in-thread solver and every child process build
    theirs here, each keeping up to ``mesh_cache_bytes`` of object models.
    """
    allowed_dirs, max_bytes, max_faces, cache_bytes = limits
    return MeshCache(allowed_dirs=list(allowed_dirs), max_bytes=max_bytes, max_faces=max_faces,
                     tol=tol, max_memory=cache_bytes)


def solve_budget(document, defaults):
    """
    Return the time budget (s) ``plan`` gives ``document`` with ``defaults``.

    The request's own ``time_budget_s`` when it is in range, else the defaults' (the node's
    ``time_budget_s`` parameter), else ``plan``'s built-in one. A request with an invalid budget
    is refused by ``plan`` before any search; its deadline uses the default.

    Examples
    --------
    >>> solve_budget({'time_budget_s': 2.5}, {'time_budget_s': 1.0})
    2.5
    >>> solve_budget({'time_budget_s': -1}, {'time_budget_s': 1.0})
    1.0

    """
    own = document.get('time_budget_s') if isinstance(document, dict) else None
    if FIELD_RANGES['time_budget_s'].reason(own) is None:
        return float(own)
    return float((defaults or {}).get('time_budget_s', BUILTIN_DEFAULTS['time_budget_s']))


class SolverProcessDied(RuntimeError):
    """The child process ended before answering."""


class SolverOverran(SolverProcessDied):
    """
    The child overran its deadline; it was killed, and a new child started.

    Attributes
    ----------
    budget_s, grace_s : float
        The request's time budget and the grace, seconds (the deadline is their sum).
    pid : int
        The killed child's process id.
    exitcode : int or None
        Its exit code (``-signal.SIGKILL`` when SIGTERM was not enough); ``None`` if the kernel
        had not ended it within ``KILL_WAIT_S`` (it is reaped later by multiprocessing).

    """

    def __init__(self, budget_s, grace_s, pid, exitcode):
        super().__init__(f'the solver overran its budget of {budget_s:g} s + grace '
                         f'{grace_s:g} s and was restarted (pid {pid} killed, exit code '
                         f'{exitcode})')
        self.budget_s, self.grace_s = budget_s, grace_s
        self.pid, self.exitcode = pid, exitcode


def _hang_if_asked(document):
    """Test-only (``TEST_HANG_ENV``): hang forever, ignoring SIGTERM, on the named request."""
    wanted = os.environ.get(TEST_HANG_ENV)
    if wanted and isinstance(document, dict) and document.get('request_id') == wanted:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        while True:
            time.sleep(60.0)


def _serve(conn):
    """Child main loop: report ready, then answer each ``(document, defaults, limits, hand)``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    caches = {}
    try:
        conn.send(_READY)
    except (OSError, ValueError):
        return
    while True:
        try:
            document, defaults, limits, hand = conn.recv()
        except (EOFError, OSError):
            return  # the parent closed the pipe or exited
        try:
            _hang_if_asked(document)
            cache = caches.get(limits)
            if cache is None:
                cache = new_mesh_cache(limits)
                caches = {limits: cache}  # limits changed: the old models are not needed
            answer = plan(document, mesh_loader=cache.load, defaults=defaults, **hand)
        except Exception as exc:  # noqa: B902 - plan never raises; a child must answer anyway
            rid = document.get('request_id') if isinstance(document, dict) else ''
            answer = error_result(rid if isinstance(rid, str) else '', 'internal_error',
                                  f'solver process: {exc!r}')
        try:
            conn.send(answer)
        except (OSError, ValueError):
            return


def _stop_child(process, conn, terminate_wait=TERMINATE_WAIT_S, kill_wait=KILL_WAIT_S):
    """
    End a child: SIGTERM, wait, SIGKILL, wait; reap it and close its pipe and sentinel.

    Returns
    -------
    int or None
        Its exit code; ``None`` when it still runs after ``kill_wait`` (left to
        multiprocessing, which reaps it later; its sentinel is then kept open).

    """
    process.terminate()
    process.join(terminate_wait)
    if process.exitcode is None:
        process.kill()
        process.join(kill_wait)
    conn.close()
    exitcode = process.exitcode
    if exitcode is not None:
        process.close()  # releases the sentinel pipe now rather than at garbage collection
    return exitcode


class SolverProcess:
    """
    One spawned child process serving ``documents.plan.plan`` calls, one at a time.

    ``plan`` is called from one thread at a time (the node gives each solver thread its own
    process, so a child killed past its deadline holds up only its own thread's requests);
    ``close`` may be called from any thread, and makes a waiting ``plan`` raise
    ``SolverProcessDied``. Every start, kill and replacement of the child happens under one
    lock, so ``close`` never races a replacement.
    """

    def __init__(self, name='formclosure_solver_process'):
        self._context = multiprocessing.get_context('spawn')
        self._name = name
        self._lock = threading.Lock()  # guards _process / _conn / _ready replacement
        self._closed = False
        self._broken = False  # the child failed a call: replace it before the next one
        self._process, self._conn, self._ready = None, None, False
        self._start()

    def _replace(self):
        """End the current child (it may be exiting still) and start a new one (lock held)."""
        _stop_child(self._process, self._conn, terminate_wait=0.0)
        self._broken = False
        self._start()

    def _start(self):
        """Start a child (lock held); it reports ready once its imports are done."""
        parent, child = self._context.Pipe()
        process = self._context.Process(target=_serve, args=(child,), name=self._name,
                                        daemon=True)
        process.start()
        child.close()
        self._process, self._conn, self._ready = process, parent, False
        self._pid = process.pid  # kept: a closed Process object no longer tells it

    def plan(self, document, defaults, limits, grace_s=None, hand=None):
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
        grace_s : float, optional
            Seconds granted beyond the request's budget (``solve_budget``); ``None``: wait for
            the answer without a limit.
        hand : dict, optional
            ``plan``'s hand arguments (``robot_description``, ``joint_positions``).

        Raises
        ------
        SolverOverran
            When the answer did not come within budget + ``grace_s`` (from the moment the
            child was serving); the child was killed and a new one started.
        SolverProcessDied
            When the child ended (or was closed) before answering; a new one is started for the
            next call unless closed.

        """
        conn = self._serving_conn()
        budget_s = solve_budget(document, defaults)
        try:
            conn.send((document, defaults, limits, hand or {}))
            if grace_s is not None and not conn.poll(budget_s + grace_s):
                raise self._overran(conn, budget_s, grace_s)
            return conn.recv()
        except (EOFError, OSError, ValueError) as exc:
            self._mark_broken()
            raise SolverProcessDied(f'the solver process ended before answering ({exc!r})')

    def _serving_conn(self):
        """Return the pipe of a child that has reported ready (replacing a failed one)."""
        with self._lock:
            if self._closed:
                raise SolverProcessDied('the solver process is closed')
            if self._broken or not self._process.is_alive():
                self._replace()
            conn, ready = self._conn, self._ready
        if not ready:
            self._await_ready(conn)
        return conn

    def _await_ready(self, conn):
        """Wait up to ``START_TIMEOUT_S`` for a new child's ready message."""
        try:
            message = conn.recv() if conn.poll(START_TIMEOUT_S) else None
        except (EOFError, OSError, ValueError) as exc:
            message = exc
        with self._lock:
            if message == _READY and conn is self._conn:
                self._ready = True
                return
            self._broken = True
        if message is None:
            raise SolverProcessDied(f'the solver process did not start within '
                                    f'{START_TIMEOUT_S:g} s')
        raise SolverProcessDied(f'the solver process ended while starting ({message!r})')

    def _mark_broken(self):
        with self._lock:
            self._broken = True

    def _overran(self, conn, budget_s, grace_s):
        """Kill the child past its deadline, start a new one; return the error to raise."""
        with self._lock:
            if self._closed or conn is not self._conn:
                return SolverProcessDied('the solver process was closed while solving')
            pid = self._pid
            exitcode = _stop_child(self._process, self._conn)
            self._broken = False
            self._start()  # the next request finds it starting (or ready)
        return SolverOverran(budget_s, grace_s, pid, exitcode)

    @property
    def pid(self):
        """Return the process id of the current (after ``close``: the last) child."""
        return self._pid

    def close(self, timeout=1.0):
        """Terminate the child, then kill it after ``timeout`` s if need be; idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            _stop_child(self._process, self._conn, terminate_wait=timeout, kill_wait=timeout)
