"""Independent steps of a block at once, in threads (OpenCV, NumPy and SciPy release the GIL)."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

__all__ = ["in_background", "run_all"]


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


class _Deferred:
    def __init__(self, job):
        self._job = job

    def result(self):
        return self._job()


def in_background(job, threads: int):
    """`job` (a callable without arguments) started in one more thread if ``threads`` ≥ 2;
    its value comes from ``.result()`` (with 1, the job runs then, in the caller's thread).
    """
    if threads < 2:
        return _Deferred(job)
    pool = ThreadPoolExecutor(max_workers=1)
    try:
        return pool.submit(job)
    finally:
        pool.shutdown(wait=False)  # the job runs on; its thread ends with it
