"""Independent steps of a block at once, in threads (OpenCV, NumPy and SciPy release the GIL)."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

__all__ = ["run_all"]


def run_all(jobs, threads: int) -> list:
    """The results of `jobs` (callables without arguments), in order.

    With ``threads`` ≥ 2 the first job runs in this thread and the others in up to
    ``threads − 1`` more, at once; with 1, one after the other. The jobs must not
    depend on each other, so that the results are the same either way.
    """
    if threads < 2 or len(jobs) < 2:
        return [job() for job in jobs]
    with ThreadPoolExecutor(max_workers=min(threads, len(jobs)) - 1) as pool:
        others = [pool.submit(job) for job in jobs[1:]]
        return [jobs[0]()] + [job.result() for job in others]
