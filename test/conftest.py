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
import os
import signal
import subprocess
import tempfile
import uuid

import pytest

DOMAIN_IDS = range(17, 101)  # valid with the default port mapping; 0 (the default) avoided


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


@pytest.fixture
def stop():
    """Return ``stop_process`` (escalating SIGINT -> SIGTERM -> SIGKILL)."""
    return stop_process
