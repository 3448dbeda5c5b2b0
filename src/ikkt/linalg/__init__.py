"""Linear algebra on the problem's structure: block-banded Jacobians and banded Cholesky."""
