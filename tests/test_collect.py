"""The scoped collectors (``ikkt.learning._collect``): one pattern behind
``violations_warned_once``, ``violations_collected`` and ``failures_collected``."""

from __future__ import annotations

import contextvars

import pytest

from ikkt.learning._collect import Scoped, collect
from ikkt.learning.heldout_notes import collect_failure, failures_collected
from ikkt.learning.kkt import violations_collected


def test_a_scope_sets_a_fresh_container_and_restores_the_previous_one() -> None:
    box: Scoped[list[int]] = Scoped("test_box", list)
    assert box.get() is None and not collect(box, 1)  # outside: nothing recorded
    with box.scope() as outer:
        assert box.get() is outer and collect(box, 1, 2)
        with box.scope() as inner:
            assert inner is not outer and collect(box, 3)
        assert box.get() is outer
    assert outer == [1, 2] and inner == [3] and box.get() is None


def test_a_scope_is_reset_when_its_block_raises() -> None:
    box: Scoped[set[str]] = Scoped("test_set", set)
    with pytest.raises(RuntimeError), box.scope():
        raise RuntimeError("out")
    assert box.get() is None


def test_a_thread_that_does_not_copy_the_context_sees_no_scope() -> None:
    box: Scoped[list[int]] = Scoped("test_ctx", list)
    with box.scope():
        assert contextvars.Context().run(box.get) is None


def test_the_library_collectors_use_it() -> None:
    assert not collect_failure("robust", "LearningError: x")  # outside: the caller logs
    with failures_collected() as failed, violations_collected() as notes:
        assert collect_failure("robust", "LearningError: x")
    assert failed == [("robust", "LearningError: x")] and notes == []
