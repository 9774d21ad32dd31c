"""Progress lines go to a terminal only: a log (pipe, file) gets none of them."""
import io
import os
import pty

from delta_core.progress import Progress


def _draw(stream):
    with Progress("work", stream=stream) as bar:
        for k in range(5):
            bar._last = -1.0          # no redraw throttling in the test
            bar.update(k / 4, f"step {k}")


def test_a_pipe_or_file_gets_no_progress():
    buf = io.StringIO()
    _draw(buf)
    assert buf.getvalue() == ""


def test_a_terminal_gets_one_line_redrawn_in_place():
    master, slave = pty.openpty()
    try:
        with os.fdopen(os.dup(slave), "w") as tty:
            _draw(tty)
        out = os.read(master, 65536).decode()
    finally:
        os.close(master)
        os.close(slave)
    assert out.count("\r") >= 5 and "work [" in out and "100.0%" in out
    assert out.rstrip("\r\n").count("\n") == 0      # one line, ended once
