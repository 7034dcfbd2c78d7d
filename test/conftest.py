"""
Shared test set-up: keep DDS on this machine, on a domain of our own, and logs in a temp dir.

The environment is set at import time, before any test module imports rclpy (conftest is
imported first), so it covers the core tests and every subprocess too:

- ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``: no multicast off the machine;
- ``ROS_LOG_DIR``: a temporary folder instead of ``~/.ros/log``;
- ``ROS_DOMAIN_ID``: a domain claimed for this run with an exclusive lock file, so that two
  runs on one machine never answer each other's requests (domain 0 is avoided).
"""

import fcntl
import functools
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import threading
import time
import uuid

import pytest

DOMAIN_IDS = range(17, 101)  # valid with the default port mapping; 0 (the default) avoided
START_TIMEOUT_S = 30.0       # a node subprocess must log "ready" within this


def _claim_domain():
    """Lock ``formclosure_ros_domain_<id>.lock`` for the first free id; keep the handle open."""
    folder = tempfile.gettempdir()
    for domain in DOMAIN_IDS:
        handle = open(os.path.join(folder, f'formclosure_ros_domain_{domain}.lock'), 'a')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return domain, handle
    raise RuntimeError('no free ROS_DOMAIN_ID left in 17..100')


os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ['ROS_LOG_DIR'] = tempfile.mkdtemp(prefix='formclosure_roslog_')
DOMAIN_ID, _DOMAIN_LOCK = _claim_domain()  # the lock lives as long as this process
os.environ['ROS_DOMAIN_ID'] = str(DOMAIN_ID)


def validating(function, schema):
    """
    Wrap a document function so that every document it returns is checked, then returned.

    The check: ``json.dumps(..., allow_nan=False)`` (no NaN or infinity, which JSON cannot
    carry) and the schema ``schema`` (``error`` for a check's error document: check results
    and errors are separate documents, a grasp_result carries its error). Installed on ``plan`` and ``check`` for the whole run
    (``_validate_every_result``), so that every result the suite produces in this process is
    checked, whatever the test asserts of it.
    """
    from formclosure_core.documents import schemas

    @functools.wraps(function)
    def validated(*args, **kwargs):
        answer = function(*args, **kwargs)
        json.dumps(answer, allow_nan=False)
        schemas.validate(answer, 'error' if schema == 'check_result' and 'error' in answer
                         else schema)
        return answer
    validated.validates = schema
    return validated


def _validate_every_result():
    import formclosure_core
    from formclosure_core.documents import check, plan
    plan.plan = validating(plan.plan, 'grasp_result')
    check.check = validating(check.check, 'check_result')
    formclosure_core.check = check.check
    formclosure_core.__dict__.pop('plan', None)  # resolved again, lazily, to the wrapper


_validate_every_result()


@pytest.fixture
def ros_namespace():
    """Return a namespace of its own for one test (``/fc_<hex>``)."""
    return '/fc_' + uuid.uuid4().hex[:12]


@pytest.fixture
def ros_context():
    """Yield an initialized ``rclpy.Context`` of its own; shut it down afterwards."""
    import rclpy
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        context.try_shutdown()


def stop_process(process, first=signal.SIGINT, timeout=10.0):
    """
    Stop a subprocess: ``first``, wait, SIGTERM, wait, SIGKILL; never wait forever.

    Returns
    -------
    tuple
        ``(returncode, signal_that_worked)``; the signal is ``None`` when it had already exited.

    """
    escalation = [first] + [s for s in (signal.SIGTERM, signal.SIGKILL) if s != first]
    for sig in escalation:
        if process.poll() is not None:
            break
        process.send_signal(sig)
        try:
            process.wait(timeout)
            return process.returncode, sig
        except subprocess.TimeoutExpired:
            continue
    return process.wait(timeout), None


def planner_command():
    """Return the ``grasp_planner`` console script beside this interpreter, else ``-m``."""
    path = Path(sys.executable).parent / 'grasp_planner'
    return [str(path)] if path.is_file() else [sys.executable, '-m', 'formclosure_ros']


class Planner:
    """A ``grasp_planner`` subprocess whose stderr is collected by a reader thread."""

    def __init__(self, namespace, argv=None, params=None, **popen):
        """Start ``argv`` (default: ``grasp_planner``) in ``namespace`` with ``-p`` params."""
        args = list(argv or planner_command()) + ['--ros-args', '-r', f'__ns:={namespace}']
        for name, value in (params or {}).items():
            args += ['-p', f'{name}:={value}']
        self.lines = []
        self.process = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                        text=True, **popen)
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self):
        for line in self.process.stderr:
            self.lines.append(line)

    def wait_for(self, fragment, timeout=START_TIMEOUT_S):
        """Wait until a stderr line contains ``fragment`` or the process exits."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if any(fragment in line for line in self.lines):
                return True
            if self.process.poll() is not None:
                break
            time.sleep(0.05)
        return any(fragment in line for line in self.lines)

    def stop(self, first=signal.SIGINT):
        """Stop with escalation from ``first``; return ``(returncode, signal that worked)``."""
        code, sig = stop_process(self.process, first)
        self.reader.join(5.0)
        return code, sig

    def log(self):
        """Return everything the process wrote to stderr so far."""
        return ''.join(self.lines)


@pytest.fixture
def planners():
    """Return ``start(namespace, argv=None, params=None, **popen) -> Planner``; stop all after."""
    started = []

    def start(*args, **kwargs):
        started.append(Planner(*args, **kwargs))
        return started[-1]
    yield start
    for planner in started:
        planner.stop()
