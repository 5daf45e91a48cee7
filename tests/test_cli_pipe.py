"""The CLI into a pipe whose reader has gone (``mgemu list | head -1``)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from app.cli import EXIT_BROKEN_PIPE
from tests._wait import BOUND_S

ROOT = Path(__file__).resolve().parents[1]


def _into_closed_pipe(*args: str) -> subprocess.CompletedProcess[bytes]:
    """Run the CLI of this checkout with stdout a pipe nobody reads (reader closed)."""
    r, w = os.pipe()
    os.close(r)  # every write to w now fails with EPIPE
    code = "import sys; from app.cli import main; sys.exit(main())"
    env = os.environ | {"PYTHONPATH": str(ROOT)}
    try:
        proc = subprocess.Popen(
            [sys.executable, "-c", code, *args], stdout=w, stderr=subprocess.PIPE, env=env
        )
    finally:
        os.close(w)
    _, err = proc.communicate(timeout=BOUND_S)
    return subprocess.CompletedProcess(proc.args, proc.returncode, b"", err)


def test_list_into_a_closed_pipe_exits_quietly() -> None:
    """`mgemu list` whose reader went away exits 141 (128 + SIGPIPE) with nothing on
    stderr: no BrokenPipeError traceback, no 'Exception ignored' at exit."""
    res = _into_closed_pipe("list")
    assert res.returncode == EXIT_BROKEN_PIPE == 141, res.stderr.decode()
    assert res.stderr == b""


def test_list_into_a_reader_prints_presets() -> None:
    """The same command with a reader prints the presets and exits 0 (the pipe case
    above is not a command that fails anyway)."""
    env = os.environ | {"PYTHONPATH": str(ROOT)}
    code = "import sys; from app.cli import main; sys.exit(main())"
    res = subprocess.run(
        [sys.executable, "-c", code, "list"], capture_output=True, env=env, timeout=BOUND_S
    )
    assert res.returncode == 0 and b"astro_landing" in res.stdout, res.stderr.decode()
