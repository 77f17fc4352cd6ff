"""Independent jobs on worker processes, with a progress bar (joblib + tqdm)."""
from __future__ import annotations

from typing import Any, Callable, Sequence


def progress_bar(total: int, desc: str, unit: str = "it"):
    """A tqdm bar on a terminal; elsewhere (a log file, CI) a line now and then."""
    import sys

    if sys.stderr.isatty():
        from tqdm import tqdm
        return tqdm(total=total, desc=desc, unit=unit, dynamic_ncols=True, leave=False)
    return LineProgress(total, desc, unit)


class LineProgress:
    """Progress as plain lines on stderr: at every tenth of the total, and at most
    ``every`` s apart otherwise (no carriage returns in a log)."""

    def __init__(self, total: int, desc: str, unit: str = "it", every: float = 60.0) -> None:
        import time

        self.total, self.desc, self.unit, self.every = total, desc, unit, every
        self.n, self._clock = 0, time.monotonic
        self._started = self._last = self._clock()

    def update(self, n: int = 1) -> None:
        import sys

        before, self.n = self.n, self.n + n
        now = self._clock()
        tenth = max(1, self.total // 10)
        if self.n // tenth > before // tenth or now - self._last >= self.every or self.n == self.total:
            self._last = now
            print(f"{self.desc}: {self.n}/{self.total} {self.unit}s, {now - self._started:.0f} s",
                  file=sys.stderr, flush=True)

    def close(self) -> None:
        pass

    def __enter__(self) -> "LineProgress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def parallel_map(function: Callable[[Any], Any], items: Sequence[Any], n_jobs: int,
                 desc: str, unit: str = "it") -> list[Any]:
    """``[function(x) for x in items]`` on ``n_jobs`` processes, in order; the bar
    advances as each job ends. ``function`` must be importable (module level)."""
    from joblib import Parallel, delayed

    results: list[Any] = [None] * len(items)
    with progress_bar(len(items), desc, unit) as bar:
        if n_jobs == 1 or len(items) < 2:
            for i, item in enumerate(items):
                results[i] = function(item)
                bar.update()
            return results
        jobs = Parallel(n_jobs=min(n_jobs, len(items)), return_as="generator_unordered")(
            delayed(_indexed)(function, i, item) for i, item in enumerate(items))
        for i, result in jobs:
            results[i] = result
            bar.update()
    return results


def _indexed(function: Callable[[Any], Any], index: int, item: Any) -> tuple[int, Any]:
    quiet_stdout()
    return index, function(item)


def quiet_stdout() -> None:
    """In a worker process: send file descriptor 1 to /dev/null. pybullet prints its
    banner and ``argv[0]=`` with C's printf at every new world, which would interleave
    with the progress bars; workers report through return values and logging (stderr)."""
    import os
    import sys

    global _QUIET
    if _QUIET:
        return
    sys.stdout.flush()
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.close(devnull)
    _QUIET = True


_QUIET = False
