"""One BLAS thread per worker process: sweeps and candidate workers share the cores by
process, not by thread. No numpy import here, so it can run before numpy loads."""

from __future__ import annotations

import os

THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def pin_blas_threads() -> None:
    """Limit BLAS/OpenMP to one thread (env for libraries not loaded yet, threadpoolctl for
    those already loaded)."""
    for name in THREAD_VARIABLES:
        os.environ[name] = "1"
    try:
        from threadpoolctl import threadpool_limits
        threadpool_limits(1)
    except ImportError:  # pragma: no cover - optional
        pass
