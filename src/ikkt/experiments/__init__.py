"""Ready-made scenes: the Panda reaching example and the paper's experiments."""
