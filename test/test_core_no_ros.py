"""formclosure_core must stay pure Python: no ROS import anywhere below it."""

import ast
from pathlib import Path

CORE = Path(__file__).resolve().parents[1] / 'formclosure_core'
FORBIDDEN_ROOTS = {'rclpy', 'launch', 'launch_ros', 'ament_index_python', 'rosidl_runtime_py'}


def _imported_roots(path):
    tree = ast.parse(path.read_text(encoding='utf-8'), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name.split('.')[0]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module.split('.')[0]


def test_core_modules_import_no_ros_packages():
    files = sorted(CORE.rglob('*.py'))
    assert len(files) >= 5
    offenders = [(f.name, root) for f in files for root in _imported_roots(f)
                 if root in FORBIDDEN_ROOTS or root.endswith('_msgs')]
    assert offenders == []


def test_core_forbidden_import_detector_catches_examples(tmp_path):
    sample = tmp_path / 'sample.py'
    sample.write_text('import rclpy.node\nfrom std_msgs.msg import String\nimport numpy\n')
    roots = set(_imported_roots(sample))
    assert {'rclpy', 'std_msgs', 'numpy'} == roots
