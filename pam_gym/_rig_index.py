"""Positions of the rig tier's parameters in the packed array the compiled physics reads.

:meth:`pam_gym.rig.RigConfig.as_array` writes them (its docstring is the table of what each
holds); :mod:`pam_gym.rig_dynamics` and :mod:`pam_gym.kernel` read them. Plain integers so
that numba folds them as constants.
"""

(Q_HYST, Q_HYST_W, Q_HYST_K1, Q_HYST_K2, Q_HYST_K3, Q_HYST_K4,
 Q_FRIC, Q_FRIC_FC, Q_FRIC_K,
 Q_LINE, Q_LINE_PHI, Q_LINE_DELAY_S, Q_V_DEAD,
 Q_HEAT, Q_HEAT_HA,
 Q_VALVE, Q_VALVE_U0, Q_VALVE_DB, Q_VALVE_NF, Q_VALVE_VENT, Q_LEAK_IN, Q_LEAK_OUT,
 Q_LATENCY) = range(23)
N_Q = 23
