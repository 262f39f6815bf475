"""Unit conversions. Inside the testbed everything is ft, s, rad, slug, lbf (JSBSim's own
units); values are converted once, where they enter (files, scenarios) or leave (reports).
"""

import math

M_PER_FT = 0.3048                       # exact, international foot
FT_PER_M = 1.0 / M_PER_FT
IN_PER_FT = 12.0
FPS_PER_KT = 1852.0 / 3600.0 / M_PER_FT  # 1 kt = 1852 m/h, about 1.68781 ft/s
RAD_PER_DEG = math.pi / 180.0
DEG_PER_RAD = 180.0 / math.pi
LBM_PER_SLUG = 32.174049                # JSBSim's slugtolb: weight (lbf) = mass (slug) * this
