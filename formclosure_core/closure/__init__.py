"""
Wrenches and every form-closure test: is the origin strictly inside the wrenches' convex hull?

``friction`` (linearized cones: m-sided pyramids), ``wrench`` (the primitive wrench matrix W,
6 x n m, torque divided by L), ``lp`` (the reference LP test, HiGHS: it confirms every answer),
``batched`` (many grasps at once), ``paper`` (the paper's test: ``reduction`` 6-D -> 3-D,
``inequality_systems`` (14) and (15), ``emptiness`` with the 8 * 2^r direction search),
``screen`` (does the LP margin reach a target? one NNLS), ``quality`` (epsilon, u).
Imports ``geometry`` and the base modules only.
"""
