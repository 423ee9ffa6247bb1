"""A signal that arrives while :func:`snapcheck.interrupts.deferred` swaps the handlers is never lost.

The block swaps three handlers one by one, on the way in and on the way out. A signal between two
swaps runs its own handler there, which raises; the handlers of the other signals must then not
be left as recorders of a finished block (every later Ctrl-C or ``kill`` would be ignored).
"""

import os
import signal

import pytest

from snapcheck import interrupts


def _kill_when(monkeypatch, condition, signum):
    """Make ``signal.signal`` send ``signum`` to this process right after the first call that meets ``condition``."""
    real_signal, sent = signal.signal, []

    def swap_then_kill(which, handler):
        out = real_signal(which, handler)
        if not sent and condition(which, handler):
            sent.append(which)
            os.kill(os.getpid(), signum)
        return out

    monkeypatch.setattr(signal, "signal", swap_then_kill)
    return sent


@pytest.fixture
def installed():
    restore = interrupts.install()
    try:
        yield {s: signal.getsignal(s) for s in interrupts.SIGNALS}
    finally:
        restore()


def test_a_signal_between_two_swaps_in_restores_every_handler(monkeypatch, installed):
    sent = _kill_when(monkeypatch, lambda which, h: which == signal.SIGINT and h is not installed[which],
                      signal.SIGTERM)
    with pytest.raises(interrupts.Interrupted) as caught:
        with interrupts.deferred():
            pass
    monkeypatch.undo()
    assert sent and caught.value.signum == signal.SIGTERM
    assert {s: signal.getsignal(s) for s in interrupts.SIGNALS} == installed


def test_a_signal_between_two_swaps_out_leaves_no_signal_ignored(monkeypatch, installed):
    sent = _kill_when(monkeypatch, lambda which, h: which == signal.SIGINT and h is installed[which], signal.SIGINT)
    with pytest.raises(interrupts.Interrupted) as caught:
        with interrupts.deferred():
            pass
    monkeypatch.undo()
    assert sent and caught.value.signum == signal.SIGINT
    # whatever handler SIGTERM holds now, a SIGTERM still ends the command
    with pytest.raises(interrupts.Interrupted) as later:
        os.kill(os.getpid(), signal.SIGTERM)
        for _ in range(1000):  # the handler runs at the next bytecode boundaries
            pass
    assert later.value.signum == signal.SIGTERM
