"""Pure numerics of trainbridge, in wings that import downwards only (a checked contract):

``presets`` (the paper's bridge and train, beams, vehicle specifications)
  > ``eurocode`` (eq. 31, EN 1991-2 factors, HSLM)
  > ``solvers`` (kinematics, the coupled solver, the partitioned bridge, results)
  > ``contact`` (rail motion under a wheel, contact laws, the active set)
  > ``bridge`` | ``track`` | ``vehicles`` (independent of each other)
  > the shared modules ``checks``, ``constants``, ``integrators``, ``jit``.

Nothing in this package imports FMI code.
"""
