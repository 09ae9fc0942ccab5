"""Shared set-up: the repository (for the golden files and scenarios) and the ctwin binary."""

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
CUBE = REPO / "scenarios" / "scenarios" / "cube-120g-closed.toml"


@pytest.fixture(scope="session")
def ctwin_binary():
    import ctwin

    binary = ctwin.find_ctwin()  # CTWIN or PATH; scripts/test sets CTWIN
    os.environ["CTWIN"] = binary
    return binary


@pytest.fixture(scope="module")
def twin(ctwin_binary):
    import ctwin

    with ctwin.Twin(CUBE, seed=1, fast=True) as t:
        yield t


def reset_signals():
    """For a child's ``preexec_fn``: SIGINT and SIGTERM at their defaults, whatever the test
    run inherited (``nohup scripts/test &`` starts it with SIGINT ignored)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def stop(process, timeout_s: float = 10.0):
    """Stop a child with SIGTERM (ctwin handles it as Ctrl-C), and kill it if it does not
    go: a failing test leaves nothing running."""
    import signal
    import subprocess

    if process is None or process.poll() is not None:
        return
    process.send_signal(signal.SIGTERM)
    try:
        process.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
