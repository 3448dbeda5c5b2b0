"""Inverse KKT learning benchmark (same as ``ikkt bench learn``)."""

import sys

from ikkt.bench.learn import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
