"""Kill and resume for the pipeline tests: a command's process group SIGKILLed mid-run."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Callable, Sequence
from pathlib import Path


def kill_when(cmd: Sequence[str], ready: Callable[[], bool], cwd: Path,
              timeout: float = 900.0, env: dict[str, str] | None = None) -> None:  # fmt: skip
    """Start ``cmd`` in ``cwd`` (with ``env``), SIGKILL its process group once ``ready()`` holds.

    Fails if the command ends first or ``ready()`` does not hold within ``timeout`` s.
    """
    proc = subprocess.Popen(list(cmd), cwd=cwd, env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)  # fmt: skip
    t0 = time.monotonic()
    try:
        while not ready():
            assert proc.poll() is None, f"finished before the kill: {proc.stderr.read()!r}"
            assert time.monotonic() - t0 < timeout
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
