"""etcgen: time-optimal electronic throttle controller synthesis and firmware generation."""

import os

from threadpoolctl import threadpool_limits

__version__ = "0.1.0"

# etcgen's linear algebra is on small matrices (the plant's 7x7 matrix exponentials, 6-D
# polytopes), where a BLAS thread pool costs more than it computes, and on a busy machine its
# spinning threads wait for a core by the millisecond; parallel work runs in processes instead.
# One thread unless the user chose otherwise: the variable for the libraries loaded later, the
# limit for those already loaded.
if "OPENBLAS_NUM_THREADS" not in os.environ:
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    threadpool_limits(limits=1, user_api="blas")
