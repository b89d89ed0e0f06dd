"""The C allocator set-up of the worker processes a study starts (docs/studies.md, "Worker memory").

Dask's nanny starts every worker with ``MALLOC_TRIM_THRESHOLD_=65536``
(``distributed.nanny.pre-spawn-environ``). Setting any glibc malloc threshold turns off glibc's
adaptive ``mmap`` threshold, so every allocation above 128 kB is a fresh ``mmap``: a page fault
per 4 kB on first use and an ``munmap`` when freed. For numerical work whose temporaries are a
few hundred kB to a few MB each, allocated and freed thousands of times per second, that is most
of the CPU time spent in the kernel (docs/performance.md). The workers of a local cluster are
therefore started with the thresholds that a plain Python process reaches by itself once its
adaptive threshold has grown to its limit: blocks up to 32 MiB come from the heap, and up to
64 MiB of freed heap stay with the process for the next one.
"""

from __future__ import annotations

import contextlib

#: glibc malloc settings of the worker processes (environment variables, read when a process
#: starts): ``mmap`` only for blocks above 32 MiB (glibc's own upper limit of its adaptive
#: threshold on 64-bit), give freed memory back to the system only beyond 64 MiB.
WORKER_MALLOC = {"MALLOC_MMAP_THRESHOLD_": "33554432", "MALLOC_TRIM_THRESHOLD_": "67108864"}

_PRE_SPAWN = "distributed.nanny.pre-spawn-environ"


@contextlib.contextmanager
def worker_allocator():
    """Within this context, Dask nannies created here start their workers with
    :data:`WORKER_MALLOC` (on top of Dask's other pre-spawn variables; a variable set in this
    process's environment still wins, as Dask documents for ``pre-spawn-environ``)."""
    import dask

    with dask.config.set({_PRE_SPAWN: {**dask.config.get(_PRE_SPAWN, {}), **WORKER_MALLOC}}):
        yield
