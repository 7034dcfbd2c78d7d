"""
The budget of a search: units of deterministic work, with a clock as the safety net.

A **work unit** is one linear program's worth of closure testing, counted where the work is done:

- every LP that HiGHS solves: the reference test and every margin LP (``closure.lp``), the
  depth LPs of Method 2 (``synthesis.potential``), the slip-room centre LP (``synthesis.robust``);
  one unit each;
- every emptiness check of the paper's test (``closure.paper.paper_closure_reduced``): one unit;
- every box that branch and prune examines (``synthesis.prover``): one unit, beside its LPs
  (a box pruned by its parent's twist solves none, but its geometry costs about as much);
- every batched closure call on B candidates (``closure.batched.batched_closure``):
  ``1 + ceil(B / 32)`` units (a call's cost is mostly fixed, and 32 candidates cost about as
  much again as one LP).

Cached verdicts are not solved again and cost nothing; the margin screen (one NNLS, a tenth of
an LP), Qhull's hulls and the geometry are not counted (each is bounded by the counted tests
around it). The count depends only on the inputs, never on how busy the machine is, so a search
bounded by work takes the same path, and gives the same answer, on a busy laptop and on a
cluster.

Work is counted in a scope: ``metered()`` makes a ``WorkMeter`` this thread's current one
(``contextvars``, so the node's threads count apart), and ``spend(units)`` adds to it (nothing
outside a scope). ``synthesis.solve.solve`` and ``synthesis.face_choice.choose_faces`` open the
scope; nested scopes (a face tuple's solve inside the face choice) share the outer meter.

A ``Budget`` is what a search checks (``exhausted``): its work (``work_end``, when the request
gave ``work_budget``) and its clock's deadline (``time_budget_s``). With a work budget the clock
is only the safety net that ends a runaway item; shares of the budget (a face tuple's, the
prover's) then divide the work, never the time. The clock is ``time.perf_counter`` unless a
scope chose another (``safety_clock``: the dataset engines' tasks use ``time.process_time``,
the worker's CPU time, so that a worker starved of CPU by other processes does not give up).
"""

import contextlib
import contextvars
from dataclasses import dataclass
import time
from typing import Callable, Optional

# Candidates of a batched closure call per unit of work, beside the unit every call costs.
BATCH_CANDIDATES_PER_UNIT = 32


class WorkMeter:
    """The units of work spent so far in a scope (``metered``); ``units`` is an int, >= 0."""

    __slots__ = ('units',)

    def __init__(self):
        self.units = 0


_METER = contextvars.ContextVar('formclosure_work_meter', default=None)
_CLOCK = contextvars.ContextVar('formclosure_safety_clock', default=time.perf_counter)


def spend(units=1):
    """Add ``units`` (int, >= 0) to the current ``WorkMeter``; nothing outside ``metered``."""
    meter = _METER.get()
    if meter is not None:
        meter.units += units


def batched_units(candidates):
    """
    Return the units of one batched closure call on ``candidates`` placements.

    Examples
    --------
    >>> [batched_units(b) for b in (1, 32, 33, 256)]
    [2, 2, 3, 9]

    """
    return 1 + -(-int(candidates) // BATCH_CANDIDATES_PER_UNIT)


def work_ended(units):
    """
    Return the message of a search the work budget ended after ``units`` units.

    Examples
    --------
    >>> work_ended(1)
    'the work budget ended the search after 1 unit'
    >>> work_ended(250)
    'the work budget ended the search after 250 units'

    """
    return f'the work budget ended the search after {units} unit' + 's' * (units != 1)


def current_meter():
    """Return this thread's current ``WorkMeter``, or None outside ``metered``."""
    return _METER.get()


@contextlib.contextmanager
def metered():
    """Count the work done inside on one ``WorkMeter`` (the enclosing scope's, when nested)."""
    meter = _METER.get()
    if meter is not None:
        yield meter
        return
    meter = WorkMeter()
    token = _METER.set(meter)
    try:
        yield meter
    finally:
        _METER.reset(token)


@contextlib.contextmanager
def safety_clock(clock):
    """Have the budgets started inside read ``clock`` (seconds, e.g. ``time.process_time``)."""
    token = _CLOCK.set(clock)
    try:
        yield
    finally:
        _CLOCK.reset(token)


@dataclass(frozen=True)
class Budget:
    """
    A search's budget: work units on a meter, and a deadline on a clock.

    Attributes
    ----------
    meter : WorkMeter
        Shared by every budget of the scope.
    work_start : int
        ``meter.units`` when the budget started (``spent`` counts from it).
    work_end : int or None
        ``meter.units`` at which the work is spent; None: no work bound (the time decides).
    deadline : float
        ``clock()`` value at which the time is spent (the safety net, with a work bound).
    clock : callable
        Seconds (``time.perf_counter`` unless ``safety_clock`` chose another).

    """

    meter: WorkMeter
    work_start: int
    work_end: Optional[int]
    deadline: float
    clock: Callable[[], float]

    @classmethod
    def start(cls, time_budget_s, work_budget=None):
        """
        Return a budget of ``time_budget_s`` seconds and ``work_budget`` units from now.

        Raises
        ------
        RuntimeError
            A work budget outside ``metered`` (its work would never be counted).

        """
        meter = _METER.get()
        if meter is None:
            if work_budget is not None:
                raise RuntimeError('a work budget needs a metered() scope to count its work')
            meter = WorkMeter()
        clock = _CLOCK.get()
        end = None if work_budget is None else meter.units + int(work_budget)
        return cls(meter, meter.units, end, clock() + float(time_budget_s), clock)

    @property
    def by_work(self):
        """Return whether the work decides (a work bound is set; the clock is the safety net)."""
        return self.work_end is not None

    @property
    def spent(self):
        """Return the units spent since the budget started."""
        return self.meter.units - self.work_start

    def work_left(self):
        """Return the units left (None without a work bound)."""
        return None if self.work_end is None else max(0, self.work_end - self.meter.units)

    def seconds_left(self):
        """Return the seconds left on the clock (negative once past the deadline)."""
        return self.deadline - self.clock()

    def work_exhausted(self):
        """Return whether the work bound is spent."""
        return self.work_end is not None and self.meter.units >= self.work_end

    def exhausted(self):
        """Return whether the search must stop: its work is spent, or its clock is past."""
        return self.work_exhausted() or self.clock() >= self.deadline

    def share(self, fraction):
        """
        Return the budget of a part of the search: ``fraction`` (0..1) of what is left.

        With a work bound, of the units left (the deadline, the safety net, stays); without,
        of the seconds left.
        """
        if self.work_end is not None:
            left = self.work_left()
            end = self.meter.units + int(fraction * left)
            return Budget(self.meter, self.meter.units, end, self.deadline, self.clock)
        now = self.clock()
        return Budget(self.meter, self.meter.units, None,
                      now + fraction * max(0.0, self.deadline - now), self.clock)

    def slot(self, time_budget_s, work_budget, slots):
        """
        Return (seconds, units) for one of ``slots`` parts of a search, or None when none is left.

        Each part has ``1 / slots`` of the whole (``time_budget_s`` seconds, ``work_budget``
        units), at most what is left. With a work bound the part's seconds are all the seconds
        left (the safety net) and its units at least 1; without, units is None.
        """
        seconds = self.seconds_left()
        if self.work_end is None:
            seconds = min(seconds, time_budget_s / slots)
            return (seconds, None) if seconds > 0.0 else None
        units = min(self.work_left(), max(1, int(work_budget) // slots))
        return (seconds, units) if seconds > 0.0 and units > 0 else None

    def ending(self, time_text):
        """
        Return what ended the search for its message.

        ``'; the work budget ended the search after N units'`` when the work is spent (N from
        ``work_start``), else ``time_text`` (the time budget's words where it ran out, or '').
        """
        if self.work_exhausted():
            return '; ' + work_ended(self.spent)
        return time_text

    @property
    def kind(self):
        """Return ``'work'`` with a work bound, else ``'time'`` (which budget decides)."""
        return 'work' if self.work_end is not None else 'time'
