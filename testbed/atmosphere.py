"""Atmosphere and gravity for the point-mass model, as functions of altitude above sea
level h_msl (ft, geometric).

`us1976` is the 1976 U.S. Standard Atmosphere computed the way JSBSim 1.3's
FGStandardAtmosphere does (no temperature bias, dry air): geometric altitude is turned
into geopotential altitude with the ISA Earth radius r0 = 6,356,766 m; temperature is
linear in geopotential altitude between the standard layer bases; pressure follows the
hydrostatic law within each layer from the sea-level 2116.228 psf; density is
P / (R T) and the speed of sound sqrt(1.4 R T), with JSBSim's R = R* / M_air. Units:
T in deg R, P in psf, rho in slug/ft^3, a in ft/s.

`exponential_density_speed_of_sound` is the paper's density fit (its eq. 10,
rho = 0.0023769 exp(-3.46e-5 h)) with the standard atmosphere's speed of sound: the
paper's cubic (eq. 11) has no printed coefficients, so it is not reproduced.

Gravity is the paper's inverse-square law g = g0 (R_E / (R_E + h))^2 (eq. 12).
"""

import math

import numba as nb
import numpy as np

from testbed.units import FT_PER_M, M_PER_FT

# ISA constants, in JSBSim's British-unit form (FGAtmosphere.h).
# R = R* / M_air = 8.31432 J/(mol K) / 0.0289645 kg/mol, in ft^2/(s^2 R): about 1716.56
R_AIR_FT2_S2_R = 8.31432 / 28.9645e-3 / (1.8 * M_PER_FT ** 2)
G0_ISA_FPS2 = 9.80665 * FT_PER_M            # standard gravity used in the hydrostatics
GAMMA_AIR = 1.4
EARTH_RADIUS_ISA_FT = 6356766.0 * FT_PER_M  # for geopotential altitude
P_SL_PSF = 2116.228

# Layer bases: geopotential altitude (ft) and temperature (deg R), FGStandardAtmosphere's
# table; the last layer extends upward.
LAYER_BASE_FT = np.array([0.0, 36089.2388, 65616.7979, 104986.8766, 154199.4751,
                          167322.8346, 232939.6325, 278385.8268, 298556.4304])
LAYER_BASE_T_R = np.array([518.67, 389.97, 389.97, 411.57, 487.17, 487.17, 386.37,
                           336.5028, 336.5028])


def _layers():
    """Lapse rates (R/ft) and base pressures (psf) of each layer."""
    lapse = np.append(np.diff(LAYER_BASE_T_R) / np.diff(LAYER_BASE_FT), 0.0)
    pressure = np.empty_like(LAYER_BASE_FT)
    pressure[0] = P_SL_PSF
    for b in range(LAYER_BASE_FT.size - 1):
        pressure[b + 1] = _layer_pressure.py_func(
            pressure[b], LAYER_BASE_T_R[b], lapse[b], LAYER_BASE_FT[b + 1] - LAYER_BASE_FT[b])
    return lapse, pressure


@nb.njit(cache=True)
def _layer_pressure(p_base, t_base, lapse, dh):
    """Hydrostatic pressure (psf) dh geopotential feet above a layer base."""
    if lapse != 0.0:
        return p_base * (t_base / (t_base + lapse * dh)) ** (G0_ISA_FPS2 / (R_AIR_FT2_S2_R * lapse))
    return p_base * math.exp(-G0_ISA_FPS2 * dh / (R_AIR_FT2_S2_R * t_base))


LAYER_LAPSE_R_FT, LAYER_BASE_P_PSF = _layers()

EXP_RHO0_SLUGFT3 = 0.0023769
EXP_BETA_PER_FT = 3.46e-5

G0_FPS2 = 32.174
EARTH_RADIUS_FT = 20925646.0


@nb.njit(cache=True)
def us1976(h_msl_ft):
    """(T deg R, P psf, rho slug/ft^3, a ft/s) at geometric altitude h_msl_ft; below sea
    level the first layer's lapse rate continues, as in JSBSim."""
    h_geo = h_msl_ft * EARTH_RADIUS_ISA_FT / (EARTH_RADIUS_ISA_FT + h_msl_ft)
    b = 0
    while b < LAYER_BASE_FT.shape[0] - 1 and h_geo >= LAYER_BASE_FT[b + 1]:
        b += 1
    dh = h_geo - LAYER_BASE_FT[b]
    t = LAYER_BASE_T_R[b] + LAYER_LAPSE_R_FT[b] * dh
    p = _layer_pressure(LAYER_BASE_P_PSF[b], LAYER_BASE_T_R[b], LAYER_LAPSE_R_FT[b], dh)
    return t, p, p / (R_AIR_FT2_S2_R * t), math.sqrt(GAMMA_AIR * R_AIR_FT2_S2_R * t)


@nb.njit(cache=True)
def density_speed_of_sound(h_msl_ft):
    """(rho slug/ft^3, a ft/s) of the 1976 U.S. Standard Atmosphere at h_msl_ft."""
    _, _, rho, a = us1976(h_msl_ft)
    return rho, a


@nb.njit(cache=True)
def exponential_density_speed_of_sound(h_msl_ft):
    """(rho slug/ft^3, a ft/s): the paper's exponential density fit with the standard
    atmosphere's speed of sound."""
    _, _, _, a = us1976(h_msl_ft)
    return EXP_RHO0_SLUGFT3 * math.exp(-EXP_BETA_PER_FT * h_msl_ft), a


@nb.njit(cache=True)
def gravity_fps2(h_msl_ft):
    """Gravitational acceleration (ft/s^2) at h_msl_ft, inverse-square from g0 at sea level."""
    r = EARTH_RADIUS_FT / (EARTH_RADIUS_FT + h_msl_ft)
    return G0_FPS2 * r * r
