"""Positions of the parameters in the packed array that the compiled physics reads.

Kept in sync with :data:`pam_gym.params.PARAM_INDEX` by a test; plain integers so that
numba folds them as constants.
"""

M, L0, B, N, K, C, MU, PS, PATM, R, GAMMA, T, CF, KAV, U_MAX, C1, C2, CR = range(18)
