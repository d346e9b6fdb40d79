"""Tests that interrupt a child process mean the same in the foreground and in the background.

A shell starts a background job (``python -m pytest -q &``, ``nohup ... &``) with
SIGINT ignored, and its children inherit that: a child that a test sends Ctrl-C
would never see it.  Every test that sends a signal starts its child with
:func:`helpers.interruptible`, which gives the child the default handlers back.
"""

from __future__ import annotations

import re
import signal
import subprocess
import sys
from pathlib import Path

from helpers import interruptible

PROBE = (
    "import signal; "
    "print('ignored' if signal.getsignal(signal.SIGINT) is signal.SIG_IGN else 'handled')"
)


def test_a_child_gets_ctrl_c_back_when_the_suite_runs_as_a_background_job():
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)  # as in a background job
    try:
        plain = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True)
        fixed = subprocess.run(
            [sys.executable, "-c", PROBE], **interruptible(capture_output=True, text=True)
        )
    finally:
        signal.signal(signal.SIGINT, old)
    assert plain.stdout.strip() == "ignored"  # what a plain child inherits
    assert fixed.stdout.strip() == "handled"


def test_every_test_that_sends_ctrl_c_starts_its_child_interruptible():
    """A test file that names SIGINT (sends it, or checks a child's handler) starts its
    children through helpers.interruptible."""
    here = Path(__file__).parent
    sends = re.compile(r"\bSIGINT\b")  # the signal a background job ignores
    offenders = []
    for path in sorted(here.rglob("test_*.py")):
        text = path.read_text()
        if path.name == Path(__file__).name or not sends.search(text):
            continue
        starts_child = any(call in text for call in ("Popen(", "subprocess.run(", "check_output("))
        if starts_child and "interruptible(" not in text:
            offenders.append(str(path.relative_to(here)))
    assert offenders == [], f"tests that signal a child without helpers.interruptible: {offenders}"
