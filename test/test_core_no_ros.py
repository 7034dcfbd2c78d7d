"""
formclosure_core must stay pure Python: no ROS import anywhere below it.

``.importlinter``'s no-ros contract (test_layering.py) names the ROS packages one by one; what it
cannot say is kept here: any package by prefix or suffix (``*_msgs``, ``rosidl_*``, ``tf2_*``,
``rmw_*``), and an import that no static graph sees (importlib, ``__import__``).
"""

import ast
from pathlib import Path
import subprocess
import sys

CORE = Path(__file__).resolve().parents[1] / 'formclosure_core'
FORBIDDEN_ROOTS = {'rclpy', 'launch', 'launch_ros', 'ament_index_python', 'rcl_interfaces',
                   'builtin_interfaces'}
FORBIDDEN_PREFIXES = ('rosidl_', 'tf2_', 'rmw_')


def _forbidden(root):
    return root in FORBIDDEN_ROOTS or root.endswith('_msgs') or root.startswith(FORBIDDEN_PREFIXES)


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
    offenders = [(f.name, root) for f in files for root in _imported_roots(f) if _forbidden(root)]
    assert offenders == []


def test_core_forbidden_import_detector_catches_examples(tmp_path):
    sample = tmp_path / 'sample.py'
    sample.write_text('import rclpy.node\nfrom std_msgs.msg import String\nimport numpy\n')
    roots = set(_imported_roots(sample))
    assert {'rclpy', 'std_msgs', 'numpy'} == roots


def test_core_imports_and_plans_with_ros_unimportable():
    # Also catches imports the AST walk cannot see (importlib, __import__): every ROS package is
    # made unimportable, then the core is imported and used.
    code = (
        "import sys\n"
        "for name in ('rclpy', 'std_msgs', 'geometry_msgs', 'visualization_msgs',\n"
        "             'rcl_interfaces', 'builtin_interfaces', 'ament_index_python'):\n"
        "    sys.modules[name] = None\n"
        "import formclosure_core, formclosure_core.documents.cli\n"
        "import formclosure_core.documents.plan, formclosure_core.closure.batched\n"
        "import formclosure_core.closure.paper\n"
        "formclosure_core.MeshCache, formclosure_core.plan, formclosure_core.pyramid_edges\n"
        "doc = {'center_of_mass': [0, 0, 0], 'contacts': [\n"
        "    {'position': [1, 0, 0], 'normal': [1, 0, 0]}]}\n"
        "print(formclosure_core.check(doc)['form_closure'])\n")
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=120, cwd=CORE.parent)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == 'False'
