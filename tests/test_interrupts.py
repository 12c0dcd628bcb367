import os
import signal

import pytest

from lilac_robot.interrupts import deferred_interrupt


def test_ctrl_c_is_held_until_the_loop_checks_and_the_handler_is_restored():
    before = signal.getsignal(signal.SIGINT)
    with deferred_interrupt() as interrupt:
        os.kill(os.getpid(), signal.SIGINT)  # a real signal, delivered to this process
        assert interrupt.requested  # the handler ran at the next bytecode, and nothing was raised
        with pytest.raises(KeyboardInterrupt):
            interrupt.check()
    assert signal.getsignal(signal.SIGINT) is before


def test_check_passes_without_a_signal():
    with deferred_interrupt() as interrupt:
        interrupt.check()
    assert not interrupt.requested
