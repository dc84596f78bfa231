import io

from tuning.campaign.progress import ProgressLine


class _Pipe(io.StringIO):
    def isatty(self) -> bool:
        return False


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


LONG = "[24/458] task 0 m=6 T=0.948 δ=0.030 → 5.016 s | best on task 5.016 s | ETA 1540 s " * 2


def test_without_a_terminal_each_update_is_one_complete_line() -> None:
    out = _Pipe()
    bar = ProgressLine(stream=out)
    assert not bar.is_live()
    for k in range(3):
        bar.update(k + 1, 3, f"{k} {LONG}")
    bar.note("a note")
    bar.close()
    assert out.getvalue().splitlines() == [f"{k} {LONG}" for k in range(3)] + ["a note"]


def test_on_a_terminal_a_live_bar_counts_and_the_lines_scroll_above_it() -> None:
    out = _Tty()
    bar = ProgressLine(stream=out)
    assert bar.is_live()
    bar.update(1, 3, "first evaluation", stage="study")
    bar.update(2, 3, "second evaluation", stage="study")
    bar.close()
    text = out.getvalue()
    assert "first evaluation" in text and "second evaluation" in text
    assert "2/3" in text and "\x1b[" in text  # the bar, drawn with terminal control sequences


def test_disabled_prints_nothing() -> None:
    out = _Tty()
    bar = ProgressLine(enabled=False, stream=out)
    bar.update(1, 2, "x")
    bar.close()
    assert out.getvalue() == ""
