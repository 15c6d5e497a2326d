"""One physics step of a model: the lean step for the models it covers, MJX's otherwise.

``tree_step`` is the lean step (kinematic trees of hinge and slide joints), ``step_flags`` the
MuJoCo disable flags a system's step may set without changing its result.
"""
