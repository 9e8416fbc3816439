"""prosthand runtime: loop, perception, geometry, gesture, intent, control, SIL world."""

import os

# numpy's and scipy's OpenBLAS pools: one thread unless the user says otherwise (set before
# numpy loads). The loop and the detector own the 2 cores of the target machine; a BLAS
# pool's spinning threads on them slowed the SIL bench 1.5x (docs/runtime.md, "Threads").
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

__version__ = "0.1.0"
