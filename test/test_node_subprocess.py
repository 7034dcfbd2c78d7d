"""
The node as a subprocess: ``grasp_planner`` answers ``grasp_client``; SIGINT/SIGTERM stop it.

Each test starts its own node in a namespace of its own (conftest: per-run ROS_DOMAIN_ID,
localhost-only discovery, ROS_LOG_DIR in a temp dir, all inherited by the children). Processes are
always stopped with escalation (SIGINT, SIGTERM, SIGKILL) and never waited for without a timeout.
"""

import json
from pathlib import Path
import signal
import subprocess
import sys
import time

from conftest import planner_command
import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / 'examples'
CLIENT_TIMEOUT_S = 30.0


def command(script, module):
    """Return the console script beside this interpreter, else ``python -m module``."""
    path = Path(sys.executable).parent / script
    return [str(path)] if path.is_file() else [sys.executable, '-m', module]


CLIENT = command('grasp_client', 'formclosure_ros.client')


def write_request(path, request_id, **changes):
    request = {'request_id': request_id, 'mesh_path': str(EXAMPLES / 'cube.obj'),
               'fixed_contacts': [{'position': [1.0, 0.1, 0.2]},
                                  {'position': [-1.0, -0.2, 0.1]},
                                  {'position': [0.1, -1.0, -0.3]}],
               'free_faces': [{'normal': [0.0, 1.0, 0.0], 'point': [0.0, 1.0, 0.0]}],
               'time_budget_s': 5.0}
    request.update(changes)
    path.write_text(json.dumps(request))
    return path


def run_client(request_path, namespace, timeout=CLIENT_TIMEOUT_S):
    args = CLIENT + [str(request_path), '--namespace', namespace, '--timeout', str(timeout)]
    return subprocess.run(args, capture_output=True, text=True, timeout=timeout + 30)


def dirs_param(*dirs):
    return '[' + ','.join(f"'{d}'" for d in dirs) + ']'


def test_subprocess_client_gets_result_then_sigint_exits_zero(planners, ros_namespace, tmp_path):
    planner = planners(ros_namespace, params={'allowed_mesh_dirs': dirs_param(EXAMPLES)})
    request = write_request(tmp_path / 'request.json', 'sub-1')
    done = run_client(request, ros_namespace)
    assert done.returncode == 0, done.stderr + planner.log()
    result = json.loads(done.stdout)
    assert result['request_id'] == 'sub-1' and result['status'] == 'ok'
    assert result['form_closure'] is True and len(result['contacts']) == 4
    assert 'form_closure=true' in done.stderr
    assert planner.wait_for("request 'sub-1': ok in")  # the one info line per request
    assert planner.stop(signal.SIGINT) == (0, signal.SIGINT), planner.log()


def test_subprocess_client_reused_request_id_gets_fresh_result(planners, ros_namespace,
                                                                 tmp_path):
    planner = planners(ros_namespace, params={'allowed_mesh_dirs': dirs_param(EXAMPLES)})
    first = run_client(write_request(tmp_path / 'a.json', 'same-id', friction_coefficient=0.0,
                                     free_faces=[0]), ros_namespace)
    second = run_client(write_request(tmp_path / 'b.json', 'same-id', time_budget_s=4.0),
                        ros_namespace)
    assert first.returncode == 0 and second.returncode == 0, second.stderr + planner.log()
    old, new = json.loads(first.stdout), json.loads(second.stdout)
    assert old['request_id'] == new['request_id'] == 'same-id'
    assert old['status'] != 'ok' and new['status'] == 'ok'  # not the first answer replayed


def test_subprocess_module_entry_sigterm_exits_zero(planners, ros_namespace, tmp_path):
    planner = planners(ros_namespace, argv=[sys.executable, '-m', 'formclosure_ros'],
                       params={'allowed_mesh_dirs': dirs_param(tmp_path)})
    request = write_request(tmp_path / 'request.json', 'sub-2')  # cube outside tmp_path
    done = run_client(request, ros_namespace)
    assert done.returncode == 1, done.stderr
    assert json.loads(done.stdout)['error']['code'] == 'path_not_allowed'
    assert planner.stop(signal.SIGTERM) == (0, signal.SIGTERM), planner.log()


@pytest.mark.parametrize('stop', [signal.SIGINT, signal.SIGTERM])
def test_subprocess_solver_processes_answer_then_stop_cleanly(planners, ros_namespace, tmp_path,
                                                              stop):
    planner = planners(ros_namespace, params={'allowed_mesh_dirs': dirs_param(EXAMPLES),
                                              'solver_processes': '2'})
    done = run_client(write_request(tmp_path / 'request.json', 'pool-1'), ros_namespace)
    assert done.returncode == 0, done.stderr + planner.log()
    assert json.loads(done.stdout)['status'] == 'ok'
    assert 'solver_processes=2' in planner.log()
    assert planner.stop(stop) == (0, stop), planner.log()  # the children do not hold it up


def test_subprocess_sigint_ignored_by_parent_still_stops(planners, ros_namespace):
    """A script that backgrounds the node leaves SIGINT ignored; the node re-installs it."""
    def ignore_sigint():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    planner = planners(ros_namespace, preexec_fn=ignore_sigint)
    assert planner.wait_for('ready:'), planner.log()
    assert planner.stop(signal.SIGINT) == (0, signal.SIGINT), planner.log()


def test_subprocess_sigterm_while_idle_exits_zero(planners, ros_namespace):
    planner = planners(ros_namespace)
    assert planner.wait_for('ready:'), planner.log()
    assert planner.stop(signal.SIGTERM) == (0, signal.SIGTERM), planner.log()


def test_subprocess_invalid_parameter_exits_two_with_reason(planners, ros_namespace):
    planner = planners(ros_namespace, params={'cone_edges': '2'})
    assert planner.process.wait(30.0) == 2
    planner.reader.join(5.0)
    assert 'cone_edges' in planner.log() and 'invalid parameters' in planner.log()


def test_subprocess_client_without_node_times_out_clearly(ros_namespace, tmp_path):
    request = write_request(tmp_path / 'request.json', 'lonely')
    started = time.monotonic()
    done = run_client(request, ros_namespace, timeout=2.0)
    assert done.returncode == 2 and done.stdout == ''
    assert 'timeout' in done.stderr and 'no grasp_planner seen' in done.stderr
    assert time.monotonic() - started < 2.0 + 25.0  # start-up plus the timeout, not forever


def test_subprocess_client_unreadable_file_exits_two(tmp_path):
    bad = tmp_path / 'bad.json'
    bad.write_text('{not json')
    done = subprocess.run(CLIENT + [str(bad)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and 'cannot read' in done.stderr


def test_subprocess_planner_help_lists_parameters():
    done = subprocess.run(planner_command() + ['--help'], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0
    for name in ('friction_coefficient', 'allowed_mesh_dirs', 'max_queue', 'publish_markers'):
        assert name in done.stdout


def test_subprocess_hand_example_ok_through_solver_processes(planners, ros_namespace, tmp_path):
    # examples/plan_hand.json through a node whose solves run in child processes (the hand
    # arguments travel through the pipe); its URDF lies in the allowed examples folder
    planner = planners(ros_namespace, params={'allowed_mesh_dirs': dirs_param(EXAMPLES),
                                              'solver_processes': '2'})
    request = json.loads((EXAMPLES / 'plan_hand.json').read_text())
    request['mesh_path'] = str(ROOT / request['mesh_path'])
    request['hand']['urdf'] = str(ROOT / request['hand']['urdf'])
    path = tmp_path / 'hand.json'
    path.write_text(json.dumps(request))
    done = run_client(path, ros_namespace)
    assert done.returncode == 0, done.stderr + planner.log()
    result = json.loads(done.stdout)
    assert result['status'] == 'ok', result['message']
    assert result['contacts'][-1]['finger_name'] == 'thumb'
    assert len(result['hand_joint_state']['name']) == 16
    assert planner.stop(signal.SIGINT) == (0, signal.SIGINT), planner.log()
