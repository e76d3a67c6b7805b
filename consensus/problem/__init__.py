"""The placement problem of the paper: bearings, G, the bounds, the potentials and the gradient law.

Section II (``placement``, ``bounds``: Theorems 1 and 2), Section III (``potentials``: eqs.
12-15; ``law``: eq. 8), one sensor's terms on plain floats (``local``), the angles at the
target (``angles``), divergence (``divergence``) and the input checks of the public
functions (``checks``). Nothing here knows of a communication graph.
"""
