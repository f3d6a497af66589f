"""Identification of the rig's parameters from its bags: pure maths, no ROS (issue 25).

Holds the regressor of eq. (1) linear in the parameters (``regressor``), the instrumental-
variable least squares and its bootstrap (``estimate``), the output-error refinement
(``output_error``) and the smoothing of measured angles into rates and accelerations
(``smoothing``). May import: the rest of heli_core only.
"""
