"""The fault kinds a scene can inject: one ``IntEnum`` per target, the one place their codes are set.

A scene names a kind (``kind = "stuck"``); the closed loop carries its code (an int64 column of the
fault tables, :class:`~mslms.testbed.faults.LoopFaults`); the compiled loop (:mod:`.loop_kernel`) and the
Python loop's reference (:mod:`.faults`) branch on every member explicitly.  A new kind is one member
here and one branch in each of those two places (and its path effect, for an actuator), which the
parametrised tests in ``tests/test_fault_kinds.py`` hold them to.
"""

from __future__ import annotations

from enum import IntEnum


class SensorFault(IntEnum):
    """What happens to the sample the controller sees."""

    DROPOUT = 0  # reads 0
    NAN = 1  # reads NaN
    STUCK = 2  # repeats its last healthy reading
    NOISE = 3  # a noise burst of rms ``value`` added
    GAIN = 4  # scaled by ``value`` (a wrong sensitivity)
    BIAS = 5  # ``value`` added (an offset: a zero drift, a ground loop), sensor units


class ActuatorFault(IntEnum):
    """What happens to the drive the stack receives."""

    DEAD = 0  # receives 0
    STUCK = 1  # holds its last healthy drive
    GAIN = 2  # scaled by ``value``
    SIGN = 3  # reversed (a wiring fault)


def kind_name(kind: IntEnum) -> str:
    """A member's name as a scene writes it."""
    return kind.name.lower()


#: the names a scene accepts, in code order
SENSOR_FAULTS = tuple(kind_name(k) for k in SensorFault)
ACTUATOR_FAULTS = tuple(kind_name(k) for k in ActuatorFault)

# the int aliases the compiled loop branches on (numba freezes a global int)
S_DROPOUT, S_NAN, S_STUCK, S_NOISE, S_GAIN, S_BIAS = map(int, SensorFault)
A_DEAD, A_STUCK, A_GAIN, A_SIGN = map(int, ActuatorFault)
