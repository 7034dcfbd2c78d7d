"""
An older revision's code, served: a benchmark script run with ``--serve`` in a git worktree of it.

Both ``hand_bench.py`` and ``real_objects_bench.py`` pair today's code with an older revision in
the same run (``--baseline REV``): the script's ``--serve`` loop reads one JSON command a line
from stdin and answers one JSON line, first ``{"ready": <formclosure_core's __file__>}``; an
unknown ``op`` (``quit``) ends it.
"""

import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile

ROOT = Path(__file__).resolve().parents[1]


class BaselineServer:
    """``script --serve`` in a worktree of ``rev`` (PYTHONPATH: the worktree; ``cwd`` there too
    when ``in_worktree``, for requests with relative paths), checked to import the worktree's
    core."""

    def __init__(self, script, rev, prefix='formclosure-baseline-', in_worktree=False):
        self.folder = tempfile.mkdtemp(prefix=prefix)
        subprocess.run(['git', '-C', str(ROOT), 'worktree', 'add', '--detach', self.folder,
                        rev], check=True, capture_output=True)
        self.rev = subprocess.run(['git', '-C', self.folder, 'rev-parse', '--short', 'HEAD'],
                                  check=True, capture_output=True, text=True).stdout.strip()
        self.process = subprocess.Popen(
            [sys.executable, str(script), '--serve'], env=dict(os.environ, PYTHONPATH=self.folder),
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
            cwd=self.folder if in_worktree else None)
        self.core = json.loads(self.process.stdout.readline())['ready']
        if not self.core.startswith(os.path.realpath(self.folder)):
            self.close()
            raise SystemExit(f'baseline: the subprocess imported {self.core}, not the worktree')

    def ask(self, command):
        """Send one command (a dict) and return its JSON answer."""
        self.process.stdin.write(json.dumps(command) + '\n')
        self.process.stdin.flush()
        line = self.process.stdout.readline()
        if not line:
            raise RuntimeError('baseline: the --serve subprocess stopped (its traceback above)')
        return json.loads(line)

    def close(self):
        """Stop the subprocess and remove the worktree."""
        if self.process.poll() is None:
            self.process.stdin.write(json.dumps({'op': 'quit'}) + '\n')
            self.process.stdin.close()
            self.process.wait(30)
        subprocess.run(['git', '-C', str(ROOT), 'worktree', 'remove', '--force', self.folder],
                       check=False, capture_output=True)
