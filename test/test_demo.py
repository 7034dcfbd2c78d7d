"""The README's quick-start demo (examples/demo.sh) runs the node, prints a form-closure grasp."""

import os
from pathlib import Path
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[1]


def test_demo_script_node_answers_bundled_request_with_closure(tmp_path):
    env = dict(os.environ, BIN=str(Path(sys.executable).parent), ROS_LOG_DIR=str(tmp_path))
    completed = subprocess.run(['bash', str(ROOT / 'examples' / 'demo.sh')], env=env,
                               capture_output=True, text=True, timeout=120)
    assert completed.returncode == 0, completed.stderr[-2000:]
    assert '"status": "ok"' in completed.stdout
    assert 'status=ok form_closure=true contacts=4' in completed.stderr
    assert 'Traceback' not in completed.stderr
