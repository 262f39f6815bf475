<?xml version="1.0"?>
<!--
  Langley Glide-Back Booster (LGBB), unpowered glide-back, for the glideback testbed.

  Sources: Pamadi, Covell, Tartabini, Murphy, AIAA 2004-5382; Pamadi, Tartabini, Starr,
  AIAA 2004-0876 (mass, inertias, geometry). The aerodynamic tables are the project's
  representative smooth subsonic model (baseline vehicle, control surfaces undeflected):
      C_L = 0.14 + CLa(M) alpha_deg - c2(M) max(alpha_deg - 16, 0)^2
      C_D = CD0(M) + K(M) (C_L - 0.12)^2
  This file is the single source of the aero tables and mass data: testbed.vehicle reads
  the same numbers for the point-mass model. Tables are clamped at their edges (JSBSim
  never extrapolates a table).

  Frames: structural frame in inches, x aft from the nose, y right, z up.

  Modelling choices (see README, "The vehicle"):
  - Lift and drag act at the centre of gravity (AERORP = CG) and no aerodynamic moment
    is modelled: the vehicle is treated as trimmed by its surfaces, and all moments come
    from the attitude-command inner loop below (a pseudo-moment loop). This is what the
    point-mass model assumes, with the loop's finite bandwidth as the difference.
  - No side force: sideslip is held near zero by the yaw channel, so turns are coordinated.
  - No propulsion: zero thrust.
-->
<fdm_config name="rlv" version="2.0" release="BETA"
            xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
            xsi:noNamespaceSchemaLocation="http://jsbsim.sourceforge.net/JSBSim.xsd">

  <fileheader>
    <author>glideback project</author>
    <description>LGBB glide-back booster, point-mass aero with attitude-command inner loop</description>
    <version>1.0</version>
  </fileheader>

  <metrics>
    <wingarea unit="FT2"> 435.0 </wingarea>
    <wingspan unit="FT"> 30.75 </wingspan>
    <chord unit="FT"> 62.5 </chord>
    <htailarea unit="FT2"> 0 </htailarea>
    <htailarm unit="FT"> 0 </htailarm>
    <vtailarea unit="FT2"> 0 </vtailarea>
    <vtailarm unit="FT"> 0 </vtailarm>
    <location name="AERORP" unit="IN"> <x> 421.2 </x> <y> 0 </y> <z> 0 </z> </location>
    <location name="EYEPOINT" unit="IN"> <x> 60 </x> <y> 0 </y> <z> 10 </z> </location>
    <location name="VRP" unit="IN"> <x> 421.2 </x> <y> 0 </y> <z> 0 </z> </location>
  </metrics>

  <mass_balance>
    <ixx unit="SLUG*FT2"> 16000 </ixx>
    <iyy unit="SLUG*FT2"> 304000 </iyy>
    <izz unit="SLUG*FT2"> 314000 </izz>
    <ixy unit="SLUG*FT2"> 0 </ixy>
    <ixz unit="SLUG*FT2"> 0 </ixz>
    <iyz unit="SLUG*FT2"> 0 </iyz>
    <emptywt unit="LBS"> 28915 </emptywt>
    <location name="CG" unit="IN"> <x> 421.2 </x> <y> 0 </y> <z> 0 </z> </location>
  </mass_balance>

  <!--
    Ground contacts. The main gear is 98.8 in aft of the CG and 110 in below it; the tail
    contact point sits 230 in aft of the main gear and 80 in above its contact, so the tail
    strikes at about 19 deg of pitch on the main gear.
    Springs: about 0.5 ft static compression; dampers about half of critical.
  -->
  <ground_reactions>
    <contact type="BOGEY" name="MAIN_LEFT">
      <location unit="IN"> <x> 520 </x> <y> -60 </y> <z> -110 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <rolling_friction> 0.02 </rolling_friction>
      <spring_coeff unit="LBS/FT"> 30000 </spring_coeff>
      <damping_coeff unit="LBS/FT/SEC"> 4000 </damping_coeff>
      <max_steer unit="DEG"> 0 </max_steer>
      <brake_group> NONE </brake_group>
      <retractable> 0 </retractable>
    </contact>
    <contact type="BOGEY" name="MAIN_RIGHT">
      <location unit="IN"> <x> 520 </x> <y> 60 </y> <z> -110 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <rolling_friction> 0.02 </rolling_friction>
      <spring_coeff unit="LBS/FT"> 30000 </spring_coeff>
      <damping_coeff unit="LBS/FT/SEC"> 4000 </damping_coeff>
      <max_steer unit="DEG"> 0 </max_steer>
      <brake_group> NONE </brake_group>
      <retractable> 0 </retractable>
    </contact>
    <contact type="BOGEY" name="NOSE">
      <location unit="IN"> <x> 150 </x> <y> 0 </y> <z> -110 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <rolling_friction> 0.02 </rolling_friction>
      <spring_coeff unit="LBS/FT"> 12000 </spring_coeff>
      <damping_coeff unit="LBS/FT/SEC"> 2000 </damping_coeff>
      <max_steer unit="DEG"> 0 </max_steer>
      <brake_group> NONE </brake_group>
      <retractable> 0 </retractable>
    </contact>
    <contact type="STRUCTURE" name="NOSE_TIP">
      <location unit="IN"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="LBS/FT"> 100000 </spring_coeff>
      <damping_coeff unit="LBS/FT/SEC"> 20000 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="TAIL">
      <location unit="IN"> <x> 750 </x> <y> 0 </y> <z> -30 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="LBS/FT"> 100000 </spring_coeff>
      <damping_coeff unit="LBS/FT/SEC"> 20000 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="LEFT_WING_TIP">
      <location unit="IN"> <x> 560 </x> <y> -184.5 </y> <z> -20 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="LBS/FT"> 100000 </spring_coeff>
      <damping_coeff unit="LBS/FT/SEC"> 20000 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="RIGHT_WING_TIP">
      <location unit="IN"> <x> 560 </x> <y> 184.5 </y> <z> -20 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="LBS/FT"> 100000 </spring_coeff>
      <damping_coeff unit="LBS/FT/SEC"> 20000 </damping_coeff>
    </contact>
  </ground_reactions>

  <propulsion/>

  <!--
    Attitude-command inner loop (pseudo-moment, feedback-linearised).
    Inputs: fcs/alpha-cmd-deg (angle of attack), fcs/bank-cmd-deg (wind-axis bank mu, the
    bank of the lift vector about the velocity vector, positive right).
    Each channel asks for an angular acceleration of a second-order loop,
        alpha:  alpha_dd = wn_a^2 (alpha_c - alpha) - 2 zeta_a wn_a alpha_dot
        mu:     mu_dd    = wn_m^2 (mu_c - mu)       - 2 zeta_m wn_m mu_dot
        beta:   r_s_dot  = wn_b^2 beta + 2 zeta_b wn_b beta_dot     (holds beta near 0)
    with wn_a = 3.0 rad/s, zeta_a = 0.8; wn_m = 2.5 rad/s, zeta_m = 0.8; wn_b = 3.0 rad/s,
    zeta_b = 0.8, limited to +/-1 rad/s^2 (pitch), +/-2 rad/s^2 (roll, yaw) and then turned
    into body moments with the rigid-body equations (gyroscopic terms cancelled):
        L = Ixx p_dot + (Izz - Iyy) q r,  M = Iyy q_dot + (Ixx - Izz) r p,
        N = Izz r_dot + (Iyy - Ixx) p q.
    The stability-axis roll acceleration (about the velocity vector at zero sideslip) maps
    to body axes through alpha. mu_dot is estimated as p_s + chi_dot sin(gamma), the exact
    wind-axis kinematics at zero sideslip, with chi_dot = ((q - alpha_dot) sin mu + r_s cos mu)/cos gamma.
    Commands are clamped to the aero table (alpha -5..25 deg) and to |mu| <= 80 deg.
  -->
  <flight_control name="attitude-command">
    <property value="0"> fcs/alpha-cmd-deg </property>
    <property value="0"> fcs/bank-cmd-deg </property>

    <channel name="wind-axis angles">
      <fcs_function name="fcs/alpha-cmd-rad">
        <function>
          <product>
            <value> 0.017453292519943295 </value>
            <max> <value> -5.0 </value> <min> <value> 25.0 </value> <property> fcs/alpha-cmd-deg </property> </min> </max>
          </product>
        </function>
      </fcs_function>
      <fcs_function name="fcs/bank-cmd-rad">
        <function>
          <product>
            <value> 0.017453292519943295 </value>
            <max> <value> -80.0 </value> <min> <value> 80.0 </value> <property> fcs/bank-cmd-deg </property> </min> </max>
          </product>
        </function>
      </fcs_function>
      <!-- sin(mu) cos(gamma_a) and cos(mu) cos(gamma_a) from Euler angles, alpha, beta -->
      <fcs_function name="fcs/sin-mu-cos-gamma">
        <function>
          <sum>
            <product> <sin><property>attitude/theta-rad</property></sin> <cos><property>aero/alpha-rad</property></cos> <sin><property>aero/beta-rad</property></sin> </product>
            <product> <sin><property>attitude/phi-rad</property></sin> <cos><property>attitude/theta-rad</property></cos> <cos><property>aero/beta-rad</property></cos> </product>
            <product> <value>-1</value> <sin><property>aero/alpha-rad</property></sin> <sin><property>aero/beta-rad</property></sin> <cos><property>attitude/phi-rad</property></cos> <cos><property>attitude/theta-rad</property></cos> </product>
          </sum>
        </function>
      </fcs_function>
      <fcs_function name="fcs/cos-mu-cos-gamma">
        <function>
          <sum>
            <product> <sin><property>attitude/theta-rad</property></sin> <sin><property>aero/alpha-rad</property></sin> </product>
            <product> <cos><property>aero/alpha-rad</property></cos> <cos><property>attitude/phi-rad</property></cos> <cos><property>attitude/theta-rad</property></cos> </product>
          </sum>
        </function>
      </fcs_function>
      <fcs_function name="fcs/bank-rad">
        <function>
          <atan2> <property>fcs/sin-mu-cos-gamma</property> <property>fcs/cos-mu-cos-gamma</property> </atan2>
        </function>
      </fcs_function>
      <fcs_function name="fcs/gamma-air-rad">
        <function>
          <atan2>
            <difference>
              <product> <cos><property>aero/alpha-rad</property></cos> <cos><property>aero/beta-rad</property></cos> <sin><property>attitude/theta-rad</property></sin> </product>
              <product>
                <sum>
                  <product> <sin><property>aero/beta-rad</property></sin> <sin><property>attitude/phi-rad</property></sin> </product>
                  <product> <sin><property>aero/alpha-rad</property></sin> <cos><property>aero/beta-rad</property></cos> <cos><property>attitude/phi-rad</property></cos> </product>
                </sum>
                <cos><property>attitude/theta-rad</property></cos>
              </product>
            </difference>
            <pow>
              <sum>
                <pow> <property>fcs/sin-mu-cos-gamma</property> <value>2</value> </pow>
                <pow> <property>fcs/cos-mu-cos-gamma</property> <value>2</value> </pow>
              </sum>
              <value>0.5</value>
            </pow>
          </atan2>
        </function>
      </fcs_function>
      <!-- stability-axis rates: p_s = p cos(alpha) + r sin(alpha), r_s = -p sin(alpha) + r cos(alpha) -->
      <fcs_function name="fcs/p-stab-rad_sec">
        <function>
          <sum>
            <product> <property>velocities/p-rad_sec</property> <cos><property>aero/alpha-rad</property></cos> </product>
            <product> <property>velocities/r-rad_sec</property> <sin><property>aero/alpha-rad</property></sin> </product>
          </sum>
        </function>
      </fcs_function>
      <fcs_function name="fcs/r-stab-rad_sec">
        <function>
          <sum>
            <product> <value>-1</value> <property>velocities/p-rad_sec</property> <sin><property>aero/alpha-rad</property></sin> </product>
            <product> <property>velocities/r-rad_sec</property> <cos><property>aero/alpha-rad</property></cos> </product>
          </sum>
        </function>
      </fcs_function>
      <fcs_function name="fcs/chi-dot-rad_sec">
        <function>
          <quotient>
            <sum>
              <product>
                <difference> <property>velocities/q-rad_sec</property> <property>aero/alphadot-rad_sec</property> </difference>
                <sin><property>fcs/bank-rad</property></sin>
              </product>
              <product> <property>fcs/r-stab-rad_sec</property> <cos><property>fcs/bank-rad</property></cos> </product>
            </sum>
            <cos><property>fcs/gamma-air-rad</property></cos>
          </quotient>
        </function>
      </fcs_function>
      <fcs_function name="fcs/bank-dot-rad_sec">
        <function>
          <sum>
            <property>fcs/p-stab-rad_sec</property>
            <product> <property>fcs/chi-dot-rad_sec</property> <sin><property>fcs/gamma-air-rad</property></sin> </product>
          </sum>
        </function>
      </fcs_function>
    </channel>

    <channel name="angular acceleration demands">
      <fcs_function name="fcs/alpha-accel-cmd-rad_sec2">
        <function>
          <difference>
            <product> <value> 9.0 </value> <difference> <property>fcs/alpha-cmd-rad</property> <property>aero/alpha-rad</property> </difference> </product>
            <product> <value> 4.8 </value> <property>aero/alphadot-rad_sec</property> </product>
          </difference>
        </function>
        <clipto> <min> -1.0 </min> <max> 1.0 </max> </clipto>
      </fcs_function>
      <fcs_function name="fcs/bank-accel-cmd-rad_sec2">
        <function>
          <difference>
            <product> <value> 6.25 </value> <difference> <property>fcs/bank-cmd-rad</property> <property>fcs/bank-rad</property> </difference> </product>
            <product> <value> 4.0 </value> <property>fcs/bank-dot-rad_sec</property> </product>
          </difference>
        </function>
        <clipto> <min> -2.0 </min> <max> 2.0 </max> </clipto>
      </fcs_function>
      <fcs_function name="fcs/yaw-stab-accel-cmd-rad_sec2">
        <function>
          <sum>
            <product> <value> 9.0 </value> <property>aero/beta-rad</property> </product>
            <product> <value> 4.8 </value> <property>aero/betadot-rad_sec</property> </product>
          </sum>
        </function>
        <clipto> <min> -2.0 </min> <max> 2.0 </max> </clipto>
      </fcs_function>
    </channel>

    <channel name="pseudo-moments">
      <!-- body-axis accelerations: p_dot = ps_dot cos(a) - rs_dot sin(a), r_dot = ps_dot sin(a) + rs_dot cos(a) -->
      <fcs_function name="fcs/roll-moment-lbsft">
        <function>
          <sum>
            <product>
              <property>inertia/ixx-slugs_ft2</property>
              <difference>
                <product> <property>fcs/bank-accel-cmd-rad_sec2</property> <cos><property>aero/alpha-rad</property></cos> </product>
                <product> <property>fcs/yaw-stab-accel-cmd-rad_sec2</property> <sin><property>aero/alpha-rad</property></sin> </product>
              </difference>
            </product>
            <product>
              <difference> <property>inertia/izz-slugs_ft2</property> <property>inertia/iyy-slugs_ft2</property> </difference>
              <property>velocities/q-rad_sec</property> <property>velocities/r-rad_sec</property>
            </product>
          </sum>
        </function>
      </fcs_function>
      <fcs_function name="fcs/pitch-moment-lbsft">
        <function>
          <sum>
            <product> <property>inertia/iyy-slugs_ft2</property> <property>fcs/alpha-accel-cmd-rad_sec2</property> </product>
            <product>
              <difference> <property>inertia/ixx-slugs_ft2</property> <property>inertia/izz-slugs_ft2</property> </difference>
              <property>velocities/r-rad_sec</property> <property>velocities/p-rad_sec</property>
            </product>
          </sum>
        </function>
      </fcs_function>
      <fcs_function name="fcs/yaw-moment-lbsft">
        <function>
          <sum>
            <product>
              <property>inertia/izz-slugs_ft2</property>
              <sum>
                <product> <property>fcs/bank-accel-cmd-rad_sec2</property> <sin><property>aero/alpha-rad</property></sin> </product>
                <product> <property>fcs/yaw-stab-accel-cmd-rad_sec2</property> <cos><property>aero/alpha-rad</property></cos> </product>
              </sum>
            </product>
            <product>
              <difference> <property>inertia/iyy-slugs_ft2</property> <property>inertia/ixx-slugs_ft2</property> </difference>
              <property>velocities/p-rad_sec</property> <property>velocities/q-rad_sec</property>
            </product>
          </sum>
        </function>
      </fcs_function>
    </channel>
  </flight_control>

  <aerodynamics>
    <axis name="LIFT">
      <function name="aero/force/lift-lbs">
        <description>Lift: qbar S C_L(alpha, Mach)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <table name="aero/coefficient/CL">
            <independentVar lookup="row">aero/alpha-deg</independentVar>
            <independentVar lookup="column">velocities/mach</independentVar>
            <tableData>
                       0.2       0.4       0.6       0.8       0.9
          -5.0     -0.0825   -0.0975   -0.1150   -0.1400   -0.1500
           0.0      0.1400    0.1400    0.1400    0.1400    0.1400
           2.0      0.2290    0.2350    0.2420    0.2520    0.2560
           4.0      0.3180    0.3300    0.3440    0.3640    0.3720
           6.0      0.4070    0.4250    0.4460    0.4760    0.4880
           8.0      0.4960    0.5200    0.5480    0.5880    0.6040
          10.0      0.5850    0.6150    0.6500    0.7000    0.7200
          12.0      0.6740    0.7100    0.7520    0.8120    0.8360
          14.0      0.7630    0.8050    0.8540    0.9240    0.9520
          16.0      0.8520    0.9000    0.9560    1.0360    1.0680
          18.0      0.9370    0.9910    1.0540    1.1320    1.1680
          20.0      1.0140    1.0740    1.1440    1.1960    1.2360
          22.0      1.0830    1.1490    1.2260    1.2280    1.2720
          25.0      1.1715    1.2465    1.3340    1.2160    1.2660
            </tableData>
          </table>
        </product>
      </function>
    </axis>
    <axis name="DRAG">
      <function name="aero/force/drag-lbs">
        <description>Drag: qbar S C_D(alpha, Mach)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <table name="aero/coefficient/CD">
            <independentVar lookup="row">aero/alpha-deg</independentVar>
            <independentVar lookup="column">velocities/mach</independentVar>
            <tableData>
                       0.2       0.4       0.6       0.8       0.9
          -5.0      0.0557    0.0523    0.0524    0.0603    0.0733
           0.0      0.0451    0.0401    0.0381    0.0401    0.0501
           2.0      0.0481    0.0434    0.0419    0.0452    0.0559
           4.0      0.0552    0.0515    0.0510    0.0579    0.0703
           6.0      0.0664    0.0642    0.0656    0.0780    0.0933
           8.0      0.0818    0.0816    0.0856    0.1057    0.1250
          10.0      0.1012    0.1037    0.1110    0.1409    0.1652
          12.0      0.1248    0.1305    0.1419    0.1837    0.2140
          14.0      0.1525    0.1620    0.1781    0.2339    0.2715
          16.0      0.1843    0.1982    0.2197    0.2917    0.3376
          18.0      0.2185    0.2372    0.2648    0.3472    0.4015
          20.0      0.2528    0.2766    0.3106    0.3873    0.4485
          22.0      0.2861    0.3153    0.3560    0.4083    0.4747
          25.0      0.3325    0.3699    0.4212    0.4004    0.4703
            </tableData>
          </table>
        </product>
      </function>
    </axis>
    <axis name="ROLL">
      <function name="aero/moment/roll-lbsft">
        <description>Roll pseudo-moment from the attitude-command loop</description>
        <property>fcs/roll-moment-lbsft</property>
      </function>
    </axis>
    <axis name="PITCH">
      <function name="aero/moment/pitch-lbsft">
        <description>Pitch pseudo-moment from the attitude-command loop</description>
        <property>fcs/pitch-moment-lbsft</property>
      </function>
    </axis>
    <axis name="YAW">
      <function name="aero/moment/yaw-lbsft">
        <description>Yaw pseudo-moment from the attitude-command loop</description>
        <property>fcs/yaw-moment-lbsft</property>
      </function>
    </axis>
  </aerodynamics>
</fdm_config>
