"""Runs CLI invocations, each in its own forked process, for the malformed-input corpus.

``python tests/cli_server.py MODULE...`` imports the heavy dependencies of the CLIs once (torch,
BoTorch, MuJoCo), then reads one JSON request per line on stdin, ``{"module", "argv", "cwd"}``, and
answers each with one JSON line ``{"status", "stdout", "stderr"}``. Every request runs in a fresh
child forked from this process, exactly as ``python -m MODULE ARGV...`` would (``runpy`` with
``run_name="__main__"``, uncaught exceptions printed as tracebacks, status 1): the child's exit
status and output are real; only the import time of the shared dependencies is paid once.
"""

from __future__ import annotations

import importlib
import json
import os
import runpy
import sys
import tempfile
import traceback


def _child(module: str, argv: list[str], cwd: str, out: int, err: int) -> None:
    """Run ``python -m module *argv`` in this (forked) process and exit with its status."""
    os.chdir(cwd)
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.dup2(out, 1)
    os.dup2(err, 2)
    sys.argv = [module, *argv]
    sys.modules.pop(module, None)  # executed afresh as __main__, as python -m does
    code = 0
    try:
        runpy.run_module(module, run_name="__main__", alter_sys=True)
    except SystemExit as exc:
        if exc.code is None:
            code = 0
        elif isinstance(exc.code, int):
            code = exc.code
        else:
            print(exc.code, file=sys.stderr)
            code = 1
    except BaseException:  # noqa: BLE001 - report like the interpreter does
        traceback.print_exc()
        code = 1
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def serve(preload: list[str]) -> None:
    """Preload ``preload`` modules, then answer requests until stdin closes."""
    for name in preload:
        importlib.import_module(name)
    print(json.dumps({"ready": True}), flush=True)
    for line in sys.stdin:
        req = json.loads(line)
        with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
            pid = os.fork()
            if pid == 0:
                _child(req["module"], req["argv"], req["cwd"], out.fileno(), err.fileno())
            _, wait_status = os.waitpid(pid, 0)
            out.seek(0)
            err.seek(0)
            answer = {
                "status": os.waitstatus_to_exitcode(wait_status),
                "stdout": out.read().decode("utf-8", "replace"),
                "stderr": err.read().decode("utf-8", "replace"),
            }
        print(json.dumps(answer), flush=True)


if __name__ == "__main__":
    serve(sys.argv[1:])
