"""The vectorized steps as compiled loops (Numba, the optional extra ``fast``).

``fused`` compiles the dac step and ``fused_flow`` the flow step, each with the numpy
passes' operations in the same order (the same bits); without Numba the numpy passes run.
"""
