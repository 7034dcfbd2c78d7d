"""
The layering contract (``.importlinter``) holds, and it fails on a back arrow with a message.

import-linter builds the import graph of ``formclosure_core`` and ``formclosure_ros`` (lazy imports
inside functions included) and checks every contract: the wings' layers, the base modules, the
synthesis wing's layers, no import circle, no ROS in the core, and the ROS side's public face.
"""

from pathlib import Path
import shutil
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINT = Path(sys.executable).parent / 'lint-imports'
CONTRACTS = ('wings', 'base', 'synthesis', 'acyclic', 'no-ros', 'ros-face')


def lint(tree):
    """Run ``lint-imports`` on the packages below ``tree``; return the finished process."""
    env = {'PATH': str(LINT.parent), 'PYTHONPATH': str(tree)}
    return subprocess.run([str(LINT), '--no-cache', '--no-logo', str(tree / '.importlinter')],
                          cwd=tree, env=env, capture_output=True, text=True, timeout=120)


def copy_of_packages(tmp_path):
    """Return a folder holding a copy of both packages and the contract file."""
    for name in ('formclosure_core', 'formclosure_ros'):
        shutil.copytree(ROOT / name, tmp_path / name,
                        ignore=shutil.ignore_patterns('__pycache__'))
    shutil.copy2(ROOT / '.importlinter', tmp_path / '.importlinter')
    return tmp_path


def test_layering_contracts_all_kept():
    done = lint(ROOT)
    assert done.returncode == 0, done.stdout + done.stderr
    assert f'Contracts: {len(CONTRACTS)} kept, 0 broken.' in done.stdout


BACK_ARROWS = [
    # (module changed, line appended, what the report must say)
    ('geometry/vectors.py', 'from formclosure_core.synthesis import context',
     'formclosure_core.geometry.vectors -> formclosure_core.synthesis.context'),
    ('synthesis/search.py', 'from formclosure_core.synthesis import solve',
     'Only synthesis.solve knows the methods'),
    ('closure/quality.py', '\ndef _f():\n    import std_msgs.msg  # noqa',
     'formclosure_core never imports ROS BROKEN'),
    ('problem.py', 'from formclosure_core.closure import lp',
     'The base modules (problem, errors, tolerances, limits, budget) import no wing BROKEN'),
    # the hand wing sits beside closure: neither imports the other, and it never imports synthesis
    ('hand/ik.py', 'from formclosure_core.closure import lp',
     'formclosure_core.hand.ik -> formclosure_core.closure.lp'),
    ('closure/lp.py', 'from formclosure_core.hand import ik',
     'formclosure_core.closure.lp -> formclosure_core.hand.ik'),
    ('hand/reach.py', 'from formclosure_core.synthesis import context',
     'formclosure_core.hand.reach -> formclosure_core.synthesis.context'),
]


@pytest.mark.parametrize('module, line, message', BACK_ARROWS, ids=[b[0] for b in BACK_ARROWS])
def test_layering_back_arrow_fails_with_message(tmp_path, module, line, message):
    tree = copy_of_packages(tmp_path)
    path = tree / 'formclosure_core' / module
    path.write_text(path.read_text() + '\n' + line + '\n')
    done = lint(tree)
    assert done.returncode != 0
    assert 'BROKEN' in done.stdout and message in done.stdout
