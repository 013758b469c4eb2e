"""Rail vehicles: the generic linear vehicle and eq. (9) (``base``), the paper's 10-DOF car
(``car10dof``), the simplified models (``simple``), the registry of models (``registry``), trains
(``trains``) and vehicles stepped on their own (``stepper``).
"""
