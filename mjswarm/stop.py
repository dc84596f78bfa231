"""Stop requests (Ctrl-C's SIGINT, SIGTERM): recorded by a handler, acted on at safe points.

Python's default SIGINT handler raises KeyboardInterrupt wherever the main thread happens to be,
a finaliser or a weak-reference callback among them (SQLAlchemy's pool callbacks under the Optuna
mirror): there the exception is printed as "Exception ignored in ..." and dropped, and the run
goes on. Here the handler raises nothing. It records the signal and writes its number to a
wake-up pipe (:func:`signal.set_wakeup_fd`), so that a wait that watches the pipe returns at once;
the long loops call :func:`check` where stopping loses nothing (between physics steps, between an
executor's waits, between decisions), and :func:`check` raises :class:`Stopped`. ``Stopped`` is a
``BaseException``: the handlers that turn a solver's or a mission's exception into a failed flight
(``except Exception``) let it through, so a stop is never stored as a result.

A command runs under :func:`command`, and its ``python -m`` module calls :func:`handle_from_start`
before its imports: the handlers hold from the first line, and a stop ends the command with one
line on stderr and exit status 128 + the signal (130 for SIGINT, 143 for SIGTERM). A second
signal while a stop is pending ends the process at once with that status (for a wait that does
not watch the pipe): everything a campaign evaluated is committed as it finishes, so nothing is
lost either way. Worker processes ignore both signals (:func:`ignore_in_worker`): the process
that owns them stops them.
"""

from __future__ import annotations

import functools
import os
import select
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, NoReturn

SIGNALS = (signal.SIGINT, signal.SIGTERM)
Main = Callable[..., int]  # a command's main: arguments → exit status
POLL_S = 0.1  # s, longest wait between two looks at a pending stop where no pipe can be watched


class Stopped(BaseException):  # noqa: N818 - a request, not an error
    """A stop was requested by ``signum``; the command exits with :attr:`status`."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def status(self) -> int:
        """Exit status of a process ended by this signal's request (the shell's 128 + n)."""
        return 128 + self.signum


class _State:
    """The pending request and the installed handlers (one set per process, main thread)."""

    def __init__(self) -> None:
        self.requested: int | None = None
        self.depth = 0
        self.read_fd: int | None = None
        self.write_fd: int | None = None
        self.previous: dict[int, object] = {}
        self.previous_wakeup = -1
        self.stopped = False  # a command ended by a stop request (for :func:`exit`)


_STATE = _State()


def requested() -> int | None:
    """The signal of the pending stop request, or None."""
    return _STATE.requested


def check() -> None:
    """Raise :class:`Stopped` if a stop was requested (call it where stopping loses nothing)."""
    if _STATE.requested is not None:
        raise Stopped(_STATE.requested)


def wakeup_fd() -> int | None:
    """A file descriptor that becomes readable when a stop is requested (None: no handlers)."""
    return _STATE.read_fd


def _on_signal(signum: int, frame: object) -> None:
    if _STATE.requested is not None:  # the second request: end now, whatever waits
        os._exit(128 + signum)
    _STATE.requested = signum


def _install() -> bool:
    """Install the handlers (the first of nested installs); False outside the main thread."""
    if threading.current_thread() is not threading.main_thread():
        return False
    state = _STATE
    if state.depth == 0:
        state.read_fd, state.write_fd = os.pipe()
        for fd in (state.read_fd, state.write_fd):
            os.set_blocking(fd, False)
        state.previous_wakeup = signal.set_wakeup_fd(state.write_fd, warn_on_full_buffer=False)
        state.previous = {s: signal.signal(s, _on_signal) for s in SIGNALS}
    state.depth += 1
    return True


def _uninstall() -> None:
    """Undo one :func:`_install`; the last restores the previous handlers and drops the request."""
    state = _STATE
    state.depth -= 1
    if state.depth > 0:
        return
    for s, handler in state.previous.items():
        signal.signal(s, handler)  # type: ignore[arg-type]
    signal.set_wakeup_fd(state.previous_wakeup)
    for fd in (state.read_fd, state.write_fd):
        if fd is not None:
            os.close(fd)
    state.read_fd = state.write_fd = None
    state.requested = None


@contextmanager
def handling() -> Iterator[None]:
    """Install the recording handlers for SIGINT and SIGTERM for the block (nested: once).

    Outside the main thread (where Python allows no handler) the block runs with the handlers
    the process has.
    """
    installed = _install()
    try:
        yield
    finally:
        if installed:
            _uninstall()


def handle_from_start() -> None:
    """Install the handlers for the rest of the process: a command's first line, before imports.

    A signal during the imports that precede ``main`` then stops at ``main``'s first safe point
    in one line instead of a traceback from inside an import.
    """
    _install()


def sleep(seconds: float) -> None:
    """Sleep up to ``seconds`` (s); a stop request ends it at once with :class:`Stopped`."""
    fd = _STATE.read_fd
    if fd is None:
        threading.Event().wait(seconds)
    else:
        select.select([fd], [], [], max(0.0, seconds))
    check()


def join(thread: threading.Thread) -> None:
    """Wait for ``thread`` to end; a stop request ends the wait with :class:`Stopped`."""
    while thread.is_alive():
        thread.join(POLL_S)
        check()


def ignore_in_worker() -> None:
    """In a worker process: ignore SIGINT and SIGTERM (its owner stops it, after its own stop)."""
    for s in SIGNALS:
        signal.signal(s, signal.SIG_IGN)


def command(prog: str, main: Callable[[], int], resumable: bool = True) -> int:
    """Run a command's ``main`` under :func:`handling`; a stop → one line, 128 + signal.

    ``resumable``: the line says that running the same command again continues.
    """
    with handling():
        try:
            return main()
        except Stopped as stop:
            _STATE.stopped = True
            hint = "; run the same command again to continue" if resumable else ""
            sys.stderr.write(f"{prog}: interrupted ({stop.args[0]}){hint}\n")
            sys.stderr.flush()
            return stop.status


def stoppable(prog: str, resumable: bool = True) -> Callable[[Main], Main]:
    """Decorator: the command ``main`` run by :func:`command` under ``prog``'s name."""

    def wrap(main: Main) -> Main:
        @functools.wraps(main)
        def run(*args: Any, **kwargs: Any) -> int:
            return command(prog, lambda: main(*args, **kwargs), resumable)

        return run

    return wrap


def exit(status: int) -> NoReturn:  # noqa: A001 - the process's exit, as sys.exit
    """End a ``python -m`` command with ``status``; after a stop, without the teardown.

    A stop leaves threads that were deciding (a GP fit on torch's thread pool) running: the
    teardown's static destructors would abort under them ("terminate called without an active
    exception", SIGABRT). Everything the command finished is committed already, and its executor
    and mirrors were closed on the way out, so the process ends at once instead.
    """
    if _STATE.stopped:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    sys.exit(status)
