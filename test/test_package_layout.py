"""
The ``ros2 run`` layout: ``colcon build`` in a temporary workspace, then run what it installed.

``ros2 run formclosure_ros grasp_planner`` runs ``<prefix>/lib/formclosure_ros/grasp_planner`` of
the package found through the ament index, so this test checks that both are installed and that
the executable, with the workspace sourced, answers a request from the installed ``grasp_client``.
colcon comes from PyPI (the ``colcon`` extra); the build takes a few seconds.
"""

import json
import os
from pathlib import Path
import shutil
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = 'formclosure_ros'
SOURCES = ('package.xml', 'setup.py', 'setup.cfg', 'resource', 'formclosure_core',
           'formclosure_ros', 'msg_schemas', 'examples')
COLCON = Path(sys.executable).parent / 'colcon'
BUILD_TIMEOUT_S = 300


def sourced(install, *argv):
    """Return a bash command line running ``argv`` after ``source install/setup.bash``."""
    return ['bash', '-c', f'source "{install}/setup.bash" && exec "$@"', 'bash', *argv]


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    """Build the package with colcon in a temporary workspace; return its root."""
    if not COLCON.is_file() or shutil.which('bash') is None:
        pytest.skip('needs colcon (pip install .[colcon]) and bash')
    ws = tmp_path_factory.mktemp('colcon_ws')
    src = ws / 'src' / PACKAGE
    src.mkdir(parents=True)
    for name in SOURCES:
        origin = ROOT / name
        if origin.is_dir():
            shutil.copytree(origin, src / name, ignore=shutil.ignore_patterns('__pycache__'))
        else:
            shutil.copy2(origin, src / name)
    env = {**os.environ, 'PATH': f'{COLCON.parent}{os.pathsep}{os.environ.get("PATH", "")}'}
    build = subprocess.run([str(COLCON), 'build', '--base-paths', 'src', '--build-base', 'build',
                            '--install-base', 'install'], cwd=ws, env=env, capture_output=True,
                           text=True, timeout=BUILD_TIMEOUT_S)
    assert build.returncode == 0, build.stdout + build.stderr
    return ws


def test_layout_colcon_build_installs_executable_and_index_marker(workspace):
    install = workspace / 'install'
    executable = install / PACKAGE / 'lib' / PACKAGE / 'grasp_planner'
    assert executable.is_file() and executable.stat().st_mode & 0o111
    assert (install / PACKAGE / 'lib' / PACKAGE / 'grasp_client').is_file()
    marker = install / PACKAGE / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
    assert marker.is_file()
    share = install / PACKAGE / 'share' / PACKAGE
    assert (share / 'package.xml').is_file()
    assert (share / 'msg_schemas' / 'grasp_request.schema.json').is_file()
    assert (share / 'examples' / 'cube.obj').is_file()


def test_layout_sourced_workspace_imports_installed_copy(workspace):
    install = workspace / 'install'
    probe = ('import formclosure_ros, formclosure_core.documents.schemas as s; '
             'print(formclosure_ros.__file__); print(s.schema_dir())')
    done = subprocess.run(sourced(install, sys.executable, '-c', probe), capture_output=True,
                          text=True, timeout=60, cwd=workspace)
    assert done.returncode == 0, done.stderr
    module, schemas = done.stdout.split()
    assert Path(module).is_relative_to(install) and Path(schemas).is_relative_to(install)


def test_layout_installed_executable_answers_request(workspace, planners, ros_namespace):
    install = workspace / 'install'
    lib = install / PACKAGE / 'lib' / PACKAGE
    examples = install / PACKAGE / 'share' / PACKAGE / 'examples'
    planner = planners(ros_namespace, argv=sourced(install, str(lib / 'grasp_planner')),
                       params={'allowed_mesh_dirs': f"['{examples}']"})
    request = workspace / 'request.json'
    request.write_text(json.dumps({
        'request_id': 'colcon-1', 'mesh_path': str(examples / 'cube.obj'),
        'fixed_contacts': [{'position': [1.0, 0.1, 0.2]}, {'position': [-1.0, -0.2, 0.1]},
                           {'position': [0.1, -1.0, -0.3]}],
        'free_faces': [{'normal': [0.0, 1.0, 0.0], 'point': [0.0, 1.0, 0.0]}],
        'time_budget_s': 5.0}))
    client = sourced(install, str(lib / 'grasp_client'), str(request),
                     '--namespace', ros_namespace, '--timeout', '30')
    done = subprocess.run(client, capture_output=True, text=True, timeout=90)
    assert done.returncode == 0, done.stderr + planner.log()
    result = json.loads(done.stdout)
    assert result['request_id'] == 'colcon-1' and result['status'] == 'ok'
    assert result['form_closure'] is True
    code, _ = planner.stop()
    assert code == 0, planner.log()
