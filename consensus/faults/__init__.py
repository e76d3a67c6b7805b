"""Runs in one process with faults: sensors that leave or rejoin and messages that are lost.

``runs`` holds the one-process fault runner (:func:`consensus.faults.runs.run_with_faults`)
and the measures over the sensors alive; ``loss`` the stateless draw that decides, in every
engine alike, whether a message is lost.
"""
