"""One measured stage in a fresh process (so that its peak memory is its own), for the scripts of
this folder: ``run_in_process(target, *args)`` calls ``target(queue, *args)`` in a spawned
process and returns the one dict it puts on ``queue``; a stage that dies without a result is a
RuntimeError naming it (not a wait for ever). The target hands its result back with
``put_measured``, which adds what the stage cost."""

from __future__ import annotations

import multiprocessing
import queue as _queue
import resource
import time


def run_in_process(name: str, target, *args) -> dict:
    ctx = multiprocessing.get_context("spawn")
    results = ctx.Queue()
    proc = ctx.Process(target=target, args=(results, *args))
    proc.start()
    while True:
        try:
            result = results.get(timeout=1.0)
            break
        except _queue.Empty:
            if not proc.is_alive():
                raise RuntimeError(f"stage {name} failed with exit code {proc.exitcode} (no result)") from None
    proc.join()
    if proc.exitcode:
        raise RuntimeError(f"stage {name} failed with exit code {proc.exitcode}")
    return result


def put_measured(queue, name: str, start: float, result: dict, wall: str = "seconds") -> None:
    """Put ``result`` on ``queue`` with the stage's name, its wall seconds since ``start``
    (``time.perf_counter``) under the key ``wall``, its CPU seconds (on a shared machine the wall
    clock measures the neighbours too) and the process's peak memory."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    queue.put(
        {
            "stage": name,
            wall: time.perf_counter() - start,
            "cpu_seconds": usage.ru_utime + usage.ru_stime,
            "peak_rss_mb": usage.ru_maxrss / 1024.0,  # Linux: kilobytes
            **result,
        }
    )
