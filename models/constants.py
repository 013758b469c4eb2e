"""Physical constants shared by the models, SI units."""
from __future__ import annotations

#: Gravitational acceleration, m/s^2 (DESIGN.md section 3; a scenario may set its own).
G_DEFAULT = 9.81
