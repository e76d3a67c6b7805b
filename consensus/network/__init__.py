"""The communication graph and its consensus weights.

Graphs from a scenario (``graphs``, ``proximity``), the Metropolis rule (``metropolis``),
the fastest-mixing weights (``optimal_weights``), the consensus rate rho and the spectrum
of W (``spectrum``, with the sparse way for large graphs in ``spectral``).
"""
