"""Unit conversion constants. SI is used internally; km/h, rpm, Wh and kW appear only at I/O edges."""

import math

KPH_TO_MPS = 1.0 / 3.6
MPS_TO_KPH = 3.6
RPM_TO_RAD_S = 2.0 * math.pi / 60.0
RAD_S_TO_RPM = 60.0 / (2.0 * math.pi)
J_TO_WH = 1.0 / 3600.0
WH_TO_J = 3600.0
W_TO_KW = 1.0e-3
KW_TO_W = 1.0e3
HP_TO_W = 745.699872  # mechanical horsepower
AS_TO_AH = 1.0 / 3600.0

ZERO_C_IN_K = 273.15
"""0 °C in kelvin (the definition of the Celsius scale): T[K] = T[°C] + ZERO_C_IN_K."""
