"""Peer comparisons: ikkt vs KOMO, SciPy SLSQP, CMA-ES, KKT-residual Adam (``ikkt bench peers``).

OpenBLAS is limited to one thread (unless ``OPENBLAS_NUM_THREADS`` is set): on a small shared
machine its spinning worker threads made single SLSQP runs up to 15x slower; ikkt's and
KOMO's times do not change (measured).
"""

import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from ikkt.bench.peers import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
