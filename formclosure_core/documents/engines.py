"""
Engines that run one task function over many items: a local process pool, or Ray.

A task is a module-level function ``task(item) -> value`` (picklable by reference, importing
nothing of Ray), the unit of work on one item; ``formclosure batch`` plans one request document
per item (``batch.plan_item``), and every batch-like command reuses the engines with its own
task. Both engines run the same function and yield ``(item, outcome)`` pairs in **completion
order**, where ``outcome`` is the task's return value or a ``Failure``:

- ``Failure('worker_died', ...)``: the process running the item died (killed, out of memory,
  a crash in native code). An item is reported so after its worker died twice: the process pool
  cannot tell which of its running items killed it, so it runs them again one at a time
  (``ProcessEngine``); Ray knows the task and retries it once (``max_retries=1``). The other
  items go on.
- ``Failure('task_raised', ...)``: the task raised (the batch tasks never do; kept for tasks
  that might).

``ProcessEngine(workers)`` is ``concurrent.futures.ProcessPoolExecutor`` whose workers are
forked by a fork server that imported the task's module once (``forkserver``, safe beside the
caller's threads, unlike ``fork``; ``spawn`` where there is no fork server), so that a pool
rebuilt after a death starts in milliseconds. The workers ignore SIGINT, so that Ctrl-C reaches
the parent only, which then aborts. ``RayEngine(workers, address)`` joins the Ray
cluster at ``address``, or reuses an initialized Ray, or starts a local one with ``num_cpus =
workers``, without the dashboard and with the workers' output kept out of the driver's stdout.
Ray is an optional extra (``pip install formclosure_ros[ray]``), imported only by ``RayEngine``.
Each engine keeps a bounded number of items in flight (``window``), so that memory does not grow
with the number of items and an interrupt loses at most that many running items.

Both engines run each item on the CPU clock (``on_cpu_clock``): the search budgets started by
the task (``budget.Budget``) read ``time.process_time``, the worker's own CPU time, instead of the
wall clock. Ray starts its workers at niceness 15, so beside busy processes a Ray worker gets
little of the CPU, and on the wall clock its items would meet ``time_budget_s`` early (the
pool's workers keep the caller's niceness, but share the cores with whatever else runs). With a
``work_budget`` (the batch items' default) the clock is only the safety net, and on CPU time a
starved worker does not give up before its work is done.
"""

import collections
import contextlib
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
import logging
import multiprocessing
import multiprocessing.forkserver
import os
import signal
import time

from formclosure_core.budget import safety_clock

LOGGER = logging.getLogger(__name__)

ENGINES = ('process', 'ray')
RAY_RETRIES = 1          # a task whose worker died is run once more, like the pool's isolation
# Items in flight per worker (pool) or per CPU (Ray): one running, one waiting, so a worker never
# waits for the parent to hand it the next item.
POOL_WINDOW_PER_WORKER = 2
RAY_WINDOW_PER_CPU = 2


@dataclass(frozen=True)
class Failure:
    """
    Why an item has no task result.

    Attributes
    ----------
    kind : {'worker_died', 'task_raised'}
    message : str
        Human-readable: which process died or what the task raised.

    """

    kind: str
    message: str


# The maths libraries' thread pools, one thread each in the workers unless the caller chose: the
# workers are the parallelism, and a pool of every core's threads in each of them oversubscribes
# the cores (Ray does the same for its workers, OMP_NUM_THREADS=1).
MATHS_THREAD_VARIABLES = ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS')


@contextlib.contextmanager
def _one_maths_thread():
    """Set the unset ``MATHS_THREAD_VARIABLES`` to 1 meanwhile (for a process started now)."""
    unset = [name for name in MATHS_THREAD_VARIABLES if name not in os.environ]
    os.environ.update({name: '1' for name in unset})
    try:
        yield
    finally:
        for name in unset:
            os.environ.pop(name, None)


def on_cpu_clock(task, item):
    """
    Return ``task(item)``, its search budgets timed by this process's CPU time.

    The engines' wrapper of every task (the module docstring): ``budget.safety_clock`` set to
    ``time.process_time`` meanwhile.
    """
    with safety_clock(time.process_time):
        return task(item)


def _ignore_sigint():
    """Pool worker initializer: Ctrl-C is the parent's business (it stops the workers)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class ProcessEngine:
    """
    A local process pool of ``workers`` processes.

    Parameters
    ----------
    workers : int
        Processes (>= 1).

    Examples
    --------
    >>> with ProcessEngine(1) as engine:
    ...     sorted(value for _, value in engine.run(abs, [-2, 1]))
    [1, 2]

    """

    name = 'process'

    def __init__(self, workers):
        if workers < 1:
            raise ValueError(f'workers must be >= 1, got {workers}')
        self.workers = workers
        self._pool = None
        methods = multiprocessing.get_all_start_methods()
        self._context = multiprocessing.get_context(
            'forkserver' if 'forkserver' in methods else 'spawn')

    def __enter__(self):
        self._pool = self._new_pool(self.workers)
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def _new_pool(self, workers):
        return ProcessPoolExecutor(workers, mp_context=self._context,
                                   initializer=_ignore_sigint)

    def _preload(self, task):
        """Have the fork server import the task's module once, and start it single-threaded."""
        if self._context.get_start_method() == 'forkserver':
            # A process-wide setting, read when the fork server first starts (later calls are
            # no-ops); without it every new worker pays the imports (about 1 s here).
            self._context.set_forkserver_preload([task.__module__])
            with _one_maths_thread():
                multiprocessing.forkserver.ensure_running()

    def close(self):
        """Shut the pool down (waiting for running items)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def abort(self):
        """Stop at once: drop queued items and terminate the workers (running items are lost)."""
        if self._pool is None:
            return
        # concurrent.futures has no public way to stop running calls before Python 3.14
        # (terminate_workers, which does this); its ``_processes`` (pid -> Process) has held the
        # workers since 3.2. Terminating only them leaves other children of the caller alone.
        workers = list((getattr(self._pool, '_processes', None) or {}).values())
        self._pool.shutdown(wait=False, cancel_futures=True)
        for process in workers:
            process.terminate()
        self._pool.shutdown(wait=True)
        self._pool = None

    def run(self, task, items):
        """
        Run ``task`` on every item; yield ``(item, value or Failure)`` as each finishes.

        At most ``POOL_WINDOW_PER_WORKER * workers`` items are in flight. When a worker dies,
        the pool breaks: the items in flight are run again one at a time in a new pool, and one
        that breaks it alone is yielded with ``Failure('worker_died')``.
        """
        self._preload(task)
        queue, suspects, running = collections.deque(items), collections.deque(), {}
        while queue or suspects or running:
            # While suspects are re-run, one item at a time, so that a death names its item.
            isolating = bool(suspects) or any(alone for _, alone in running.values())
            source, window = ((suspects, 1) if isolating
                              else (queue, POOL_WINDOW_PER_WORKER * self.workers))
            while source and len(running) < window:
                item = source.popleft()
                running[self._pool.submit(on_cpu_clock, task, item)] = (item,
                                                                        source is suspects)
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            if any(isinstance(f.exception(), BrokenProcessPool) for f in done):
                yield from self._broken(running, suspects)
                continue
            for future in done:
                item, _ = running.pop(future)
                yield item, _outcome(future)

    def _broken(self, running, suspects):
        """Yield what finished before the pool broke; queue or report the rest; new pool."""
        wait(running)  # a broken pool fails every call it still had
        for future, (item, alone) in list(running.items()):
            if not isinstance(future.exception(), BrokenProcessPool):
                yield item, _outcome(future)
            elif alone:
                LOGGER.warning('a worker died running %r alone: reported', item)
                yield item, Failure('worker_died', 'the worker process died running this item '
                                    '(twice: once among others, then alone)')
            else:
                suspects.append(item)
        running.clear()
        self._pool.shutdown(wait=True)
        self._pool = self._new_pool(self.workers)


def _outcome(future):
    """Return a finished future's value, or ``Failure('task_raised')``."""
    exc = future.exception()
    if exc is None:
        return future.result()
    return Failure('task_raised', f'{type(exc).__name__}: {exc}')


class RayEngine:
    """
    Ray tasks, on a local Ray or a cluster.

    Parameters
    ----------
    workers : int
        A local Ray's ``num_cpus`` (ignored when joining a cluster or reusing a Ray).
    address : str, optional
        A running cluster's address (``ray start --head`` prints it; ``auto``: the one on this
        machine). Default: reuse the Ray this process initialized, else start a local one.

    Raises
    ------
    ImportError
        When Ray is not installed, naming the extra.

    """

    name = 'ray'

    def __init__(self, workers, address=None):
        if workers < 1:
            raise ValueError(f'workers must be >= 1, got {workers}')
        self.workers, self.address = workers, address
        self._ray, self._owned, self._refs = None, False, {}

    def __enter__(self):
        try:
            import ray
        except ImportError as exc:
            raise ImportError(f'--engine ray needs Ray: pip install "formclosure_ros[ray]" '
                              f'({exc})') from exc
        self._ray = ray
        if not ray.is_initialized():
            local = {'num_cpus': self.workers} if self.address is None else {}
            ray.init(address=self.address, include_dashboard=False, log_to_driver=False,
                     logging_level=logging.WARNING, **local)
            self._owned = True
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    @property
    def window(self):
        """Tasks kept in flight: ``RAY_WINDOW_PER_CPU`` per CPU of the cluster."""
        cpus = int(self._ray.cluster_resources().get('CPU', self.workers))
        return max(1, RAY_WINDOW_PER_CPU * cpus)

    def close(self):
        """Disconnect; shut Ray down when this engine started it."""
        if self._ray is not None and self._owned:
            self._ray.shutdown()
        self._ray, self._owned = None, False

    def abort(self):
        """Cancel the tasks in flight (their workers are killed), then ``close``."""
        if self._ray is not None:
            for ref in self._refs:
                self._ray.cancel(ref, force=True)
            self._refs.clear()
        self.close()

    def run(self, task, items):
        """Run ``task`` on every item as Ray tasks; yield ``(item, value or Failure)``."""
        ray, queue, window = self._ray, collections.deque(items), self.window
        remote = ray.remote(max_retries=RAY_RETRIES, retry_exceptions=False)(on_cpu_clock)
        while queue or self._refs:
            while queue and len(self._refs) < window:
                item = queue.popleft()
                self._refs[remote.remote(task, item)] = item
            (ref,), _ = ray.wait(list(self._refs), num_returns=1)
            item = self._refs.pop(ref)
            yield item, self._outcome(ref)

    def _outcome(self, ref):
        """Return a finished task's value, or the ``Failure`` Ray reports."""
        exceptions = self._ray.exceptions
        try:
            return self._ray.get(ref)
        except exceptions.RayTaskError as exc:
            return Failure('task_raised', str(exc).strip().splitlines()[-1])
        except exceptions.RayError as exc:
            return Failure('worker_died', f'{type(exc).__name__}: the worker process died '
                           f'running this item (tried {1 + RAY_RETRIES} times)')


def make_engine(name, workers, address=None):
    """
    Return an engine (not yet entered) by name.

    Raises
    ------
    ValueError
        An unknown name, or ``address`` with the process engine.

    """
    if name == 'process':
        if address is not None:
            raise ValueError('--address needs --engine ray')
        return ProcessEngine(workers)
    if name == 'ray':
        return RayEngine(workers, address)
    raise ValueError(f'unknown engine {name!r}; one of {ENGINES}')
