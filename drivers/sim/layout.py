"""The simulated ECP 220's array layouts: which float64 cell of ``state`` and ``params``
holds what (units in the comments), shared by the kernels (drivers/sim/plant.py) and the
parameter builder (drivers/sim/plant_params.py). Numba sees these as compile-time constants.
"""

from __future__ import annotations

import math

# -- state layout (float64) -------------------------------------------------------------
S_THM = 0  # motor angle, rad
S_WM = 1  # motor speed, rad/s
S_THW = 2  # load angle, rad
S_WW = 3  # load speed, rad/s
S_I = 4  # motor current, A
S_ZM = 5  # motor bristle deflection, rad
S_ZW = 6  # load bristle deflection, rad
S_T = 7  # plant time, s
S_NOISE = 8  # friction noise n(t), relative
S_NOISE_T = 9  # next noise update time, s
S_RNG = 10  # Park-Miller LCG state (exact integer in float64)
S_V = 11  # motor terminal voltage last applied, V
S_CUT = 12  # sign of the pulse current the amplifier is still cutting (0 = none, holds 0 V)
N_STATE = 13

# -- parameter layout (float64) ---------------------------------------------------------
P_KT = 0
P_KE = 1
P_R = 2
P_L = 3
P_JM = 4
P_JW = 5
P_RM = 6
P_RW = 7
P_KB = 8
P_CB = 9
P_AV = 10
P_VSAT = 11
P_DAC_LSB = 12
P_DAC_FS = 13  # DAC codes for effort 1
P_DAC_HALF = 14  # 2^(bits-1)
P_ADC_LSB = 15
P_ADC_HALF = 16
P_RSENSE = 17
P_LOAD_CPR = 18
P_MOTOR_CPR = 19
P_COUNTER_MOD = 20
P_M_TC = 21
P_M_TS = 22
P_M_WS = 23
P_M_S0 = 24
P_M_S1 = 25
P_M_S2 = 26
P_M_NEG = 27
P_W_TC = 28
P_W_TS = 29
P_W_WS = 30
P_W_S0 = 31
P_W_S1 = 32
P_W_S2 = 33
P_W_NEG = 34
P_NOISE_STD = 35
P_NOISE_DT = 36
P_NOISE_RHO = 37
P_HMAX = 38
P_TAB_N = 39
P_AMP_K0 = 40  # V/A, the amplifier's current feedback at DAC code 0 (0 = holds 0 V)
P_SPRING_K = 41  # N·m/rad on the load, the return spring's rate (0 = no spring)
P_SPRING_TH0 = 42  # rad, the load angle at which the spring is relaxed
P_AMP_HOLD = 43  # 1 = after the cut (the current's first zero crossing) hold 0 V; 0 = off
P_TAB0 = 44  # first of TAB_N + 1 table entries (the last repeats the first)
TAB_N = 1024  # a power of two (see _position_factor)
TAB_OFFSET = float(2**20)
N_PARAMS = P_TAB0 + TAB_N + 1

TWO_PI = 2.0 * math.pi
LCG_A = 16807.0
LCG_M = 2147483647.0
