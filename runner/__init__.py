"""The kanoa command line and experiment runner (sweeps, workers, MCAP recording)."""

import os

# One BLAS/OpenMP thread per process, set before numpy loads: the runner's parallelism is its
# worker processes (no nested threads fighting for the cores), and a process with one thread
# takes Ctrl-C in its main thread, where kanoa.mdp.check can hold it back from Storm's Z3.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
