"""Ctrl-C and SIGTERM: recorded, never swallowed, one line and 128 + signal, nothing lost."""

from __future__ import annotations

import gc
import os
import random
import signal
import sqlite3
import subprocess
import sys
import threading
import time
import weakref
from collections.abc import Callable, Sequence
from pathlib import Path

import pytest

from mjswarm import stop
from tuning.watch.observers import has_optuna

REPO = Path(__file__).resolve().parent.parent
SIGNALS = (signal.SIGINT, signal.SIGTERM)


def env() -> dict[str, str]:
    out = dict(os.environ)
    out["PYTHONPATH"] = os.pathsep.join(p for p in (out.get("PYTHONPATH"), str(REPO)) if p)
    return out


def handlers_installed(pid: int) -> bool:
    """Whether ``pid`` catches SIGTERM (Python's default leaves it uncaught: ours are in)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    caught = int(next(line for line in status.splitlines() if line.startswith("SigCgt:"))[7:], 16)
    return bool(caught >> (signal.SIGTERM - 1) & 1)


def interrupt(
    cmd: Sequence[str], cwd: Path, ready: Callable[[], bool], signum: int, delay: float = 0.0,
) -> tuple[int, str]:  # fmt: skip
    """Start ``cmd``, send ``signum`` to its group ``delay`` s after ``ready()``; (status, stderr).

    As Ctrl-C in a terminal does, the signal reaches every process of the group (the workers too).
    """
    proc = subprocess.Popen(list(cmd), cwd=cwd, env=env(), start_new_session=True, text=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
                            )  # fmt: skip (Ctrl-C reaches it even if pytest runs with it ignored)
    t0 = time.monotonic()
    try:
        while not (handlers_installed(proc.pid) and ready()):
            assert proc.poll() is None, f"finished before the signal: {proc.stderr.read()!r}"
            assert time.monotonic() - t0 < 600
            time.sleep(0.01)
        time.sleep(delay)
        os.killpg(proc.pid, signum)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.returncode, err


def assert_one_line_stop(status: int, err: str, signum: int, resumable: bool = True) -> None:
    name = signal.Signals(signum).name
    assert status == 128 + signum, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert f"interrupted ({name})" in lines[0], err
    assert ("run the same command again to continue" in lines[0]) == resumable, err


def test_a_signal_inside_a_finaliser_is_recorded_not_swallowed():
    """The failure of KeyboardInterrupt: raised in a weakref callback, printed, dropped."""
    unraisable: list[object] = []
    hook, sys.unraisablehook = sys.unraisablehook, unraisable.append

    class Thing:
        pass

    try:
        with stop.handling():
            thing = Thing()
            weakref.finalize(thing, os.kill, os.getpid(), signal.SIGINT)
            del thing
            gc.collect()
            assert stop.requested() == signal.SIGINT
            with pytest.raises(stop.Stopped) as stopped:
                stop.check()
            assert stopped.value.status == 130
        assert stop.requested() is None  # the handlers and the request end with the block
    finally:
        sys.unraisablehook = hook
    assert unraisable == []


@pytest.mark.timeout(60)
def test_a_stop_ends_a_sleep_and_a_join_at_once():
    with stop.handling():
        threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGTERM)).start()
        with pytest.raises(stop.Stopped) as stopped:
            stop.sleep(600.0)  # the test's timeout fails it if the stop does not end the sleep
        assert stopped.value.status == 143
    busy = threading.Thread(target=time.sleep, args=(600.0,), daemon=True)
    busy.start()
    with stop.handling():
        threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGINT)).start()
        with pytest.raises(stop.Stopped):
            stop.join(busy)


def test_a_command_returns_the_status_of_the_signal_and_says_so_on_one_line(capsys):
    def main() -> int:
        os.kill(os.getpid(), signal.SIGTERM)
        stop.check()
        return 0

    assert stop.command("prog", main) == 143
    assert capsys.readouterr().err == (
        "prog: interrupted (SIGTERM); run the same command again to continue\n"
    )
    assert stop.command("prog", lambda: 0, resumable=False) == 0  # no request: main's status


def test_a_signal_before_main_stops_at_mains_first_safe_point():
    """A command module's first lines install the handlers: a Ctrl-C during its imports waits."""
    script = (
        "import os, signal, sys, time\n"
        "from mjswarm import stop\n"
        "stop.handle_from_start()\n"
        "os.kill(os.getpid(), signal.SIGINT)\n"
        "time.sleep(0.2)  # the imports before main\n"
        "sys.exit(stop.command('prog', lambda: (stop.check(), 0)[1]))\n"
    )
    done = subprocess.run([sys.executable, "-c", script], env=env(), capture_output=True,
                          text=True, timeout=120)  # fmt: skip
    assert_one_line_stop(done.returncode, done.stderr, signal.SIGINT)


# ---- a campaign signalled at many moments, the Optuna mirror writing after every evaluation ----

FLAGS = ["--tasks", "0,1", "--init-per-task", "2", "--iterations", "12", "--objective",
         "tuning.synthetic:evaluate", "--executor", "local", "--workers", "2", "--fit-maxiter",
         "30", "--polish", "2", "--confirm", "0", "--quiet", "--json"]  # fmt: skip
BUDGET = 2 * 2 + 12


def campaign(tmp: Path, name: str) -> list[str]:
    return [sys.executable, "-m", "tuning.average", "--study", name, "--storage",
            str(tmp / f"{name}.db"), "--out", str(tmp / f"{name}.yaml"), *FLAGS]  # fmt: skip


def finished(db: Path) -> list[tuple]:
    if not db.exists():
        return []
    try:
        with sqlite3.connect(db, timeout=30) as con:
            return con.execute(
                "SELECT idx, round, m, T, delta_opt, task, seed, status, reward FROM evaluations "
                "WHERE status != 'running' ORDER BY idx"
            ).fetchall()
    except sqlite3.OperationalError:  # not created yet
        return []


@pytest.mark.slow
@pytest.mark.skipif(not has_optuna(), reason="the mirror needs optuna")
def test_a_campaign_stopped_at_many_moments_resumes_to_the_uninterrupted_run(tmp_path):
    import optuna

    from tuning.watch.mirror import KEY, mirror_url

    rng = random.Random(7)
    db = tmp_path / "s.db"
    moments = [0, 0, 1, 3, 5, 7, 9, 11, 13]  # evaluations finished at the signal (0: imports)
    for k, after in enumerate(moments):
        before = finished(db)
        signum = SIGNALS[k % 2]
        delay = 0.0 if k == 0 else rng.uniform(0.0, 0.3)
        status, err = interrupt(campaign(tmp_path, "s"), tmp_path,
                                lambda n=after: len(finished(db)) >= n, signum, delay)  # fmt: skip
        if status == 0:  # the campaign finished before the signal: nothing to stop any more
            assert len(finished(db)) == BUDGET
            break
        assert "Exception ignored" not in err and "Traceback" not in err, err
        assert_one_line_stop(status, err, signum)
        assert set(before) <= set(finished(db))  # nothing evaluated is lost or changed
    for name in ("s", "full"):
        done = subprocess.run(campaign(tmp_path, name), cwd=tmp_path, env=env(),
                              capture_output=True, text=True, timeout=600)  # fmt: skip
        assert done.returncode == 0, done.stderr
    assert finished(db) == finished(tmp_path / "full.db")
    assert len(finished(db)) == BUDGET
    mirrored = optuna.load_study(study_name="s", storage=mirror_url(tmp_path / "s.optuna.db"))
    keys = [t.system_attrs[KEY] for t in mirrored.get_trials(deepcopy=False)]
    assert sorted(keys) == list(range(BUDGET))  # every evaluation mirrored once


# ---- the other long commands ----


def test_a_mission_stopped_in_flight_leaves_no_recording(tmp_path):
    cmd = [sys.executable, "-m", "mjswarm.play", "--circle", "16", "--radius", "12",
           "--seed", "1"]  # fmt: skip
    status, err = interrupt(cmd, tmp_path, lambda: True, signal.SIGINT, delay=1.5)
    if status == 0:
        pytest.skip("the mission ended within 1.5 s of the handlers: nothing left to stop")
    assert_one_line_stop(status, err, signal.SIGINT, resumable=False)
    assert not list((tmp_path / "recordings").glob("*.rrd"))


@pytest.mark.slow
def test_a_table_build_stopped_between_rows_resumes_with_every_row_once(tmp_path):
    table = tmp_path / "t.db"
    cmd = [sys.executable, "-m", "tuning.table", "build", "--out", str(table),
           "--compute-profile", "orin-nano", "--tasks", "0,2", "--m", "2,3", "--n-T", "2",
           "--n-delta", "2", "--workers", "2", "--quiet"]  # fmt: skip

    def rows() -> int:
        try:  # read-only: the build must create the file itself
            with sqlite3.connect(f"{table.as_uri()}?mode=ro", uri=True, timeout=30) as con:
                return con.execute("SELECT COUNT(*) FROM rows").fetchone()[0]
        except sqlite3.OperationalError:
            return 0

    status, err = interrupt(cmd, tmp_path, lambda: rows() >= 2, signal.SIGTERM)
    assert_one_line_stop(status, err, signal.SIGTERM)
    kept = rows()
    assert 2 <= kept < 16
    done = subprocess.run(cmd, cwd=tmp_path, env=env(), capture_output=True, text=True,
                          timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr
    with sqlite3.connect(table) as con:
        keys = con.execute("SELECT task, m, T, delta_opt FROM rows").fetchall()
    assert len(keys) == len(set(keys)) == 16


def test_an_export_stopped_in_its_flights_leaves_no_folder(tmp_path):
    out = tmp_path / "export"
    cmd = [sys.executable, "-m", "mjswarm.export", "task5", "--out", str(out)]
    status, err = interrupt(cmd, tmp_path, lambda: True, signal.SIGTERM, delay=1.0)
    if status == 0:
        pytest.skip("the export ended within 1 s of the handlers: nothing left to stop")
    assert_one_line_stop(status, err, signal.SIGTERM, resumable=False)
    assert not out.exists()
