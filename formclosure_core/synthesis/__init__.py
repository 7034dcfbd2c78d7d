"""
Placing the free fingers on their faces so that the grasp is form-closure, u as small as possible.

``context`` (the shared search state: the joint lam parameterization, W affine in lam, the
objective u, the start, the infeasibility proofs), the methods ``default``, ``search`` (the
paper's Method 1) and ``potential`` (its Method 2), their parts ``boundary_descent`` and
``direction_seeds``, and ``solve`` (dispatch, reference-LP confirmation, quality). Methods import
``context``, never ``solve``. Imports ``closure``, ``geometry`` and the base modules; this file
imports nothing (the methods import ``context`` through it).
"""
