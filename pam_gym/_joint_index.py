"""Positions of the joint's quantities in the packed array its compiled physics reads.

:meth:`pam_gym.joint.JointParams.as_array` writes them (a test holds the two in step);
:mod:`pam_gym.joint_dynamics` reads them. Plain integers so that numba folds them as
constants.
"""

R_PULLEY, LINK_MASS, LINK_LENGTH, JOINT_DAMPING, INERTIA, X_OFFSET, X_WORKSPACE, GRAVITY = (
    range(8)
)
THETA_MAX = 8
N_JOINT = 9
