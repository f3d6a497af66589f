"""heli-sil core: the physics, the laws and the run's settings, in plain numpy/scipy/Numba.

Holds the model (eq. 1: ``model``, ``kernels``, ``stops``, ``integrate``, ``plant``), the
controller laws behind one interface (``signals``, ``law``, ``pid``, ``nnpd`` with its
network ``neural_net``, ``filters``, ``lqr``, ``design``, ``controller_settings``), the
reference and the excitation, the metrics, the scenario and parameter files (``scenario``,
``params``, ``config``, ``settings``), seeding, the in-process closed loop (``simulate``), its
solve_ivp physics baseline (``scipy_baseline``) and the identification's estimators
(``identify``).

May import: nothing of the project (the bottom layer) and no rclpy. Time steps and random
generators are arguments. The layers are checked by import-linter (pyproject.toml).
"""
