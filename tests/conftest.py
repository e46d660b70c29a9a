"""Shared test set-up."""

import signal

import pytest


@pytest.fixture(autouse=True, scope="session")
def _sigint_as_python_sets_it():
    """Ctrl-C as Python normally has it (``default_int_handler``), even when the suite was started in the
    background of a non-interactive shell, which starts it with SIGINT ignored (inherited by every child):
    the Ctrl-C tests send SIGINT to fhm and its subprocesses."""
    previous = signal.getsignal(signal.SIGINT)
    if previous is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    if previous is signal.SIG_IGN:
        signal.signal(signal.SIGINT, previous)
