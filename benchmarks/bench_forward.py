"""Forward-solver scaling benchmark (same as ``ikkt bench forward``)."""

import sys

from ikkt.bench.forward import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
