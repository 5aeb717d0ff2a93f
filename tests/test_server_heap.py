"""app.server.heap: a departed client's cycles are collected until it is gone, and one
still referenced is reported (a leak), never collected for ever."""

from __future__ import annotations

import gc
import logging
import weakref

from app.server import heap


class _Client:
    pass


def _run_now(delays: list[float]):
    def call_later(delay_s, fn):
        delays.append(delay_s)
        fn()

    return call_later


def test_a_client_in_a_cycle_is_freed_by_the_first_collection():
    was = gc.isenabled()
    gc.disable()
    try:
        client = _Client()
        client.me = client  # a cycle: reference counting alone never frees it
        gone = weakref.ref(client)
        del client
        assert gone() is not None
        delays: list[float] = []
        given_back = []
        heap.collect_departed(gone, _run_now(delays), give_back=lambda: given_back.append(1))
        assert gone() is None and delays == []
        assert given_back == [1]  # once the client is gone
    finally:
        if was:
            gc.enable()


def test_a_client_still_referenced_is_retried_then_reported(caplog):
    kept = _Client()
    delays: list[float] = []
    given_back = []
    with caplog.at_level(logging.WARNING, logger="app.server.heap"):
        heap.collect_departed(
            weakref.ref(kept),
            _run_now(delays),
            tries=3,
            every_s=0.5,
            give_back=lambda: given_back.append(1),
        )
    assert delays == [0.5, 0.5]  # three collections in all
    assert given_back == []  # nothing was freed
    assert "still referenced" in caplog.text


def test_freeze_moves_the_heap_out_of_collections_and_release_undoes_it():
    try:
        frozen = heap.freeze_startup_heap()
        assert frozen > 0 and gc.get_freeze_count() == frozen
    finally:
        heap.release_startup_heap()
    assert gc.get_freeze_count() == 0


def test_freed_memory_is_given_back_on_glibc():
    # this project's machines run glibc: malloc_trim is there, and is called
    assert heap.give_back_freed_memory() is True
