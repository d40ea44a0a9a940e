"""The console entry point ``sphpipe.cli:run`` called in the test's own process (no
interpreter start: for the many short error and message cases)."""

import subprocess
import sys
import traceback


def cli_here(args, capsys, monkeypatch, cwd):
    """Run ``sphpipe ARGS`` in ``cwd``: a CompletedProcess (returncode, stdout, stderr).
    An exception other than SystemExit is what a child process would print as a
    traceback, so it is put into stderr as one."""
    from sphpipe import cli

    monkeypatch.chdir(cwd)
    monkeypatch.setattr(sys, "argv", ["sphpipe", *map(str, args)])
    capsys.readouterr()
    try:
        cli.run()
        code = 0
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else 1
    except Exception:  # noqa: BLE001  (the point is to catch anything)
        sys.stderr.write(traceback.format_exc())
        code = 1
    out, err = capsys.readouterr()
    return subprocess.CompletedProcess(args, code, out, err)
