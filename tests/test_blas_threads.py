"""BLAS threads held to a process's share of the cores (ikkt.parallel): workers of
ikkt.parallel.ordered_map and the ikkt command; a thread count the environment sets stands."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from ikkt import parallel
from ikkt.cli import main

needs_fork = pytest.mark.skipif(not parallel.can_fork(), reason="fork-based workers: Linux only")


def blas_threads() -> list[int]:
    """The thread count of every BLAS library loaded here (numpy's and SciPy's OpenBLAS)."""
    return [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]


@pytest.fixture
def two_threads() -> Iterator[None]:
    """Every loaded BLAS at 2 threads for the test (restored after): more than one worker's
    share on a 2-core machine, so that lowering can be seen."""
    import scipy.linalg  # noqa: F401  (SciPy's own OpenBLAS loaded, as ikkt loads it)

    with threadpool_limits(2, user_api="blas"):
        if max(blas_threads(), default=0) < 2:
            pytest.skip("this BLAS cannot run 2 threads here")
        yield


@pytest.fixture
def no_thread_variables(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in parallel.THREAD_VARIABLES:
        monkeypatch.delenv(name, raising=False)


def test_lower_threads_lowers_every_library_and_never_raises(two_threads: None) -> None:
    assert len(blas_threads()) >= 1 and set(blas_threads()) == {2}
    parallel.lower_blas_threads(5)
    assert set(blas_threads()) == {2}  # already below: kept
    parallel.lower_blas_threads(1)
    assert set(blas_threads()) == {1}
    parallel.lower_blas_threads(3)
    assert set(blas_threads()) == {1}


@needs_fork
def test_a_worker_runs_its_share_of_the_cores(two_threads: None) -> None:
    share = max(1, parallel.available() // 2)
    seen = list(parallel.ordered_map(lambda _: blas_threads(), range(4), workers=2))
    assert all(counts and max(counts) <= min(2, share) for counts in seen), seen
    assert set(blas_threads()) == {2}  # the caller's own setting is not touched
    # one process: the loop runs here, with the caller's threads
    assert (
        list(parallel.ordered_map(lambda _: blas_threads(), range(2), workers=1))
        == [blas_threads()] * 2
    )


def test_the_command_runs_one_thread(
    two_threads: None, no_thread_variables: None, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["robots"]) == 0
    capsys.readouterr()
    assert set(blas_threads()) == {1}
    # and the libraries loaded later (and the processes it starts) start with one
    assert os.environ["OPENBLAS_NUM_THREADS"] == "1"


@pytest.mark.parametrize("name", parallel.THREAD_VARIABLES)
def test_a_count_the_environment_sets_stands(
    two_threads: None, no_thread_variables: None, monkeypatch: pytest.MonkeyPatch, name: str
) -> None:
    monkeypatch.setenv(name, "2")
    assert parallel.thread_count_set()
    parallel.one_blas_thread_unless_set()
    assert set(blas_threads()) == {2}
    monkeypatch.setenv(name, " ")  # blank: not a count
    assert not parallel.thread_count_set()
    parallel.one_blas_thread_unless_set()
    assert set(blas_threads()) == {1}
