"""Live view flags of ``mjswarm.play`` (--spawn, --connect, --viewer): refused in one line before
anything flies where they cannot work, and a streamed mission flies exactly as an unwatched one."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mjswarm.errors import ConfigError
from mjswarm.review.live import connect_url

REPO = Path(__file__).resolve().parent.parent
HEADLESS = {
    k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")
} | {"PYTHONPATH": str(REPO)}


def play(*args: str, cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mjswarm.play", *args], cwd=cwd, env=env or HEADLESS,
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="display check is for Linux")
@pytest.mark.parametrize(
    ("flags", "needle"),
    [
        (["--spawn"], "--spawn: no display"),
        (["--viewer"], "--viewer: no display"),
        (["--viewer", "--spawn"], "no display"),
    ],
)
def test_a_window_without_a_display_is_refused_in_one_line_before_flying(
    tmp_path: Path, flags: list[str], needle: str
) -> None:
    out = play("task0", *flags, cwd=tmp_path)
    assert out.returncode == 2, out.stderr
    (line,) = out.stderr.strip().splitlines()
    assert needle in line and "error:" in line
    assert out.stdout == "" and list(tmp_path.iterdir()) == []  # nothing flown, nothing written


def test_connect_to_no_viewer_is_refused_in_one_line(tmp_path: Path) -> None:
    out = play("task0", "--connect", f"127.0.0.1:{free_port()}", cwd=tmp_path)
    assert out.returncode == 2
    (line,) = out.stderr.strip().splitlines()
    assert "no Rerun viewer listening" in line
    assert list(tmp_path.iterdir()) == []


def test_connect_addresses() -> None:
    assert connect_url("127.0.0.1:9877") == "rerun+http://127.0.0.1:9877/proxy"
    assert connect_url("viewer.local") == "rerun+http://viewer.local:9876/proxy"
    url = "rerun+http://10.0.0.2:9876/proxy"
    assert connect_url(url) == url
    for bad in ("host:port", "a:b:c", "http://x:1/proxy", ":9876", "h:70000"):
        with pytest.raises(ConfigError, match="--connect"):
            connect_url(bad)


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("rerun") is None, reason="needs the rerun CLI")
def test_a_streamed_mission_flies_as_an_unwatched_one_and_reaches_the_viewer(
    tmp_path: Path,
) -> None:
    port = free_port()
    live = tmp_path / "live.rrd"
    # A headless stand-in for a viewer: the rerun CLI saving what it receives.
    server = subprocess.Popen(
        ["rerun", "--save", str(live), "--port", str(port)], cwd=tmp_path,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),  # even under nohup
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                assert time.monotonic() < deadline, "the rerun server did not start"
                time.sleep(0.2)
        args = ["task1", "--deterministic", "2", "--json", "--no-record"]
        watched = play(*args, "--connect", f"127.0.0.1:{port}", cwd=tmp_path)
        assert watched.returncode == 0, watched.stderr
        plain = play(*args, cwd=tmp_path)
    finally:
        os.killpg(server.pid, signal.SIGINT)
        server.wait(timeout=120)  # it flushes the file first; slow on a loaded machine

    def outcome(text: str) -> dict:
        d = json.loads(text)
        for key in ("wall_time", "cpu_time"):
            d.pop(key)
        for drone in d["drones"]:
            drone.pop("cpu_time")
        return d

    assert outcome(watched.stdout) == outcome(plain.stdout)
    assert live.stat().st_size > 10_000  # the scene, the poses, the plans reached the viewer
    assert b"world/drones/d01" in live.read_bytes()
