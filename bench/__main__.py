"""``python -m bench``: see :mod:`bench.cli`."""

import os

# One BLAS/OpenMP thread before numpy is imported: benchmark workers are single-threaded.
for _k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_k, "1")

from bench.cli import main  # noqa: E402

raise SystemExit(main())
