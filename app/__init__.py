"""mgemu: experiment console for a microgravity emulation testbed."""

import os

# Single-threaded BLAS, set before numpy is first imported (a user's own setting wins).
# mgemu's matrices are 3x3 to 7x7, where OpenBLAS's threads only spin: each burst of calls
# (scipy's expm in the admittance's discretization) wakes a thread that spins for tens of
# ms, a core the 1 kHz loop needs on a 2-core lab PC. Measured, `mgemu preview soft_landing`:
# 3.56-3.74 s of CPU with the default threads, 3.27-3.29 s with one.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

__version__ = "0.1.0"
