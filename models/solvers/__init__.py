"""Solving a passage: the passage's kinematics, the coupled solver (``coupled``, its per-block
wheel terms ``coupled_terms`` and its compiled step ``coupled_kernels``), the bridge's side of a
partitioned step (``partitioned``), the results and the deck-acceleration meter.
"""
