"""The command line's exit (issue 22, teardown): the garbage collector's objects are frozen on the way out, so the
interpreter's final collections do not walk everything torch, numba and pandas made; atexit handlers still run."""

from __future__ import annotations

import subprocess
import sys


def test_the_command_line_freezes_the_collector_before_the_interpreter_exits():
    code = ("import atexit, gc, sys\n"
            "atexit.register(lambda: print('frozen at exit:', gc.get_freeze_count() > 0))\n"
            "sys.argv = ['uuvgrukf', '--version']\n"
            "from uuvgrukf.cli import main\n"
            "main()")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip().splitlines()[-1] == "frozen at exit: True", proc.stdout
