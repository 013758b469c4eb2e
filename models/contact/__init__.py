"""The wheel-rail interface: the rail motion under a wheel (``rail``, eqs. 17-19), the contact laws
and flights (``laws``), the compiled contact system of a coupled step (``compiled``) and unilateral
contact on the bridge's side of a partitioned step (``partitioned``).
"""
