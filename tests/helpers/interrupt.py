"""A run killed right after a checkpoint, for the resume tests."""

from contextlib import contextmanager

import pytest

from taichi_flutter.time import results as results_module


class Interrupted(Exception):
    """Raised by the patched checkpoint writer in place of a kill."""


@contextmanager
def interrupted_after_first_checkpoint(monkeypatch):
    """Inside the block, the first checkpoint is written completely, then :class:`Interrupted` stops the run
    (as a kill right after the write would); the block must end in that interruption."""
    real = results_module.write_checkpoint

    def write_then_die(*args, **kw):
        real(*args, **kw)
        raise Interrupted

    monkeypatch.setattr(results_module, "write_checkpoint", write_then_die)
    try:
        with pytest.raises(Interrupted):
            yield
    finally:
        monkeypatch.setattr(results_module, "write_checkpoint", real)
