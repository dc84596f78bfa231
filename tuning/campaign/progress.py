"""Progress of the long commands (campaigns, the evaluation, the reproduction) on stderr.

On a terminal: a live bar (``rich.progress``: done/total, elapsed, remaining) with each update's
line printed above it. Anywhere else (a log file, CI, ``nohup``): one complete line per update,
written as is, never wrapped or cut, so that a log reads and greps line by line.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import IO, TYPE_CHECKING, Any

if TYPE_CHECKING:
    from tuning.campaign.objective import EvalRecord, EvalSpec
    from tuning.campaign.store import StoredEval


class ProgressLine:
    """Reports ``update(done, total, text)`` as a live bar on a terminal, else as plain lines.

    Args:
        enabled: False prints nothing.
        stream: where to write (default: stderr).
        terminal: force the live bar on (True) or off (False); default: ``stream`` is a terminal.
    """

    def __init__(
        self, enabled: bool = True, stream: IO[str] | None = None, terminal: bool | None = None
    ) -> None:
        self.enabled = enabled
        self.stream = stream
        self._terminal = terminal
        self._bar: Any = None
        self._task: Any = None

    @property
    def out(self) -> IO[str]:
        """The stream written to (stderr unless given)."""
        return self.stream if self.stream is not None else sys.stderr

    def is_live(self) -> bool:
        """True when updates are shown as a live bar (the stream is a terminal)."""
        if self._terminal is not None:
            return self._terminal
        isatty = getattr(self.out, "isatty", None)
        return bool(isatty and isatty())

    def _start(self, total: int | None) -> None:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        console = Console(file=self.out, highlight=False, force_terminal=True)
        self._bar = Progress(
            TextColumn("[progress.description]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            TextColumn("ETA"),
            TimeRemainingColumn(),
            console=console,
            transient=False,
        )
        self._bar.start()
        self._task = self._bar.add_task("", total=total)

    def update(self, done: int | None, total: int | None, text: str, stage: str = "") -> None:
        """One finished unit: ``text`` is printed (above the bar on a terminal), the bar moved."""
        if not self.enabled:
            return
        if not self.is_live():
            self.out.write(text + "\n")
            self.out.flush()
            return
        if self._bar is None:
            self._start(total)
        self._bar.console.print(text, markup=False, highlight=False, soft_wrap=True)
        if done is not None:
            self._bar.update(self._task, completed=done, total=total, description=stage)

    def note(self, text: str) -> None:
        """A line that is not a unit of work."""
        self.update(None, None, text)

    def close(self) -> None:
        """Stop the live bar (it stays on screen at its last state)."""
        if self._bar is not None:
            self._bar.stop()
            self._bar = None


def fmt_theta(p: dict[str, float]) -> str:
    """θ in one short text: ``m=3 T=0.800 δ=0.050``."""
    return f"m={int(p['m'])} T={p['T']:.3f} δ={p['delta_opt']:.3f}"


def finished_line(
    progress: ProgressLine,
    evals: Sequence[StoredEval],
    spec: EvalSpec,
    record: EvalRecord,
    total: int,
    per_eval_s: float,
    stage: str,
) -> None:
    """Report a campaign's finished evaluation: outcome, best on its task so far and ETA.

    Args:
        progress: where to report.
        evals: the study's evaluations as stored (with this one finished).
        spec: the evaluation's spec.
        record: its record.
        total: evaluations of the budget.
        per_eval_s: s of wall clock per evaluation finished so far in this process.
        stage: the study's name.
    """
    finished = [e for e in evals if e.record is not None]
    best = min(
        (e.record.mission_time for e in finished if e.record.success and e.spec.task == spec.task),
        default=None,
    )
    eta = per_eval_s * max(0, total - len(finished))
    if record.success:
        outcome = f"{record.mission_time:.3f} s"
    else:  # a failed or crashed evaluation has no mission time
        outcome = f"{record.status} ({record.reason})"
    best_text = "—" if best is None else f"{best:.3f} s"
    progress.update(
        len(finished),
        total,
        f"[{len(finished)}/{total}] task {spec.task} {fmt_theta(spec.params)} → "
        f"{outcome} | best on task {best_text} | ETA {eta:.0f} s",
        stage=stage,
    )
