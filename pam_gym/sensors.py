"""The rig's sensors: string potentiometer (position) and pressure transducer.

Each reading is the true value plus white Gaussian noise, then rounded to the DAQ's
quantum; a zero standard deviation or quantum switches that part off. Compiled with numba.
"""

from __future__ import annotations

from numba import njit

__all__ = ["measure"]


@njit(cache=True, inline="always")
def measure(true_value: float, noise_std: float, quantum: float, z: float) -> float:
    """A sensor reading: quantum * round((true + noise_std * z) / quantum).

    :param true_value: the quantity, SI unit. :param noise_std: noise, same unit.
    :param quantum: resolution, same unit (0: none). :param z: a standard-normal draw.
    """
    value = true_value + noise_std * z
    if quantum > 0.0:
        return quantum * round(value / quantum)
    return value
