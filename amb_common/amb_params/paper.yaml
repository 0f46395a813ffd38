# The bench's one source of truth for physical parameters.
#
# Source: Zhu, Jin, Xu, "Dynamic Responses of Rotor Drops onto Double-decker Catcher Bearing"
# (NUAA), Table 1 (AMB), Table 2 (rotor and DDCB) and the text of sections 2-4.
# Units are in the key names, exactly as the paper prints them; amb_params converts every
# value to SI once, at load. Entries marked ASSUMPTION are not in the paper: each is named here,
# with the reason for its default, and is a row of the sensitivity table (docs/REPORT, docs/model.md §9).

rotor:
  mass_kg: 2.14                      # m_r, Table 2
  transverse_moi_kg_mm2: 1.6e4       # J, Table 2
  polar_moi_kg_mm2: 380.0            # J_z, Table 2
  unbalance_eccentricity_mm: 0.008   # e_r, Table 2
  journal_radius_mm: 5.875           # R_r, Table 2
  amb_offset_m: 0.116                # l_a, distance AMB plane - mass centre, Table 2
  cb_offset_m: 0.163                 # l_b, distance CB plane - mass centre, Table 2
  sensor_offset_m: 0.09              # l_s (printed l_c), distance probe plane - mass centre
  spin_speed_hz: 200.0               # rotor speed at the power cut, section 4

gravity:
  # The AMB axes are rotated 45 deg from vertical: 9.8 m/s^2 split equally on x and y (Table 2).
  gx_m_s2: 6.93
  gy_m_s2: 6.93

amb:
  pole_area_cm2: 1.96                # A, Table 1
  turns: 130                         # N, Table 1
  mu0_uH_per_m: 1.2566370614359172   # mu_0 = 0.4*pi uH/m, Table 1
  air_gap_mm: 0.25                   # x_0, nominal air gap, section 2
  # ASSUMPTION: Table 1 lost the bias current. 1.0 A gives k_x = 2.66e5 N/m, k_i = 66.6 N/A and
  # a bias flux density mu0*N*I0/(2*x0) = 0.33 T, typical of a small radial AMB.
  bias_current_A: 1.0
  # ASSUMPTION: the largest |control current| the plant accepts from a controller, as a multiple of
  # I0. The linearised force law (eq. 2, F = k_x x + k_i i_c) holds only while both coils of the
  # differential pair carry current, |i_c| <= I0 (controller.current_limit_A saturates the
  # amplifier there too). sim_node refuses a command beyond it and holds the last good one (ROS
  # parameter command_current_limit_A, default this x bias_current_A); the plant's model is never
  # driven outside the law it implements.
  command_current_limit_per_bias: 1.0
  # Force law of each axis. linear: eq. 2, F = k_x x + k_i i_c (the paper's model; the default, so
  # the paper's results do not move). nonlinear: the differential pair eq. 2 linearises,
  # F = k[(I0+i)^2/(x0-x)^2 - (I0-i)^2/(x0+x)^2] with k = mu0 A N^2/4 (amb_plant.elements.amb).
  force_model: linear
  # ASSUMPTION (nonlinear only): gap flux density at which the iron saturates,
  # B -> B / (1 + (B/B_s)^n)^(1/n); 0 = no saturation. Silicon-steel laminations saturate at about
  # 1.2-1.6 T; the bias flux is 0.33 T.
  saturation_flux_density_T: 0.0
  # ASSUMPTION (nonlinear only): sharpness n of the saturation knee above. Laminated silicon steel
  # is nearly linear (constant permeability) up to the knee and flat beyond it: with n = 8 and
  # B_s = 1.2 T the curve is 4e-6 below the straight line at the 0.33 T bias, so the operating-point
  # gains are eq. 2's (k_x, k_i within 0.01 %), 2.6 % below it at 1 T, 21 % at 1.5 T, and
  # B_s / 2^(1/8) = 0.92 B_s at B = B_s. (B_s tanh(B/B_s) bends from the start: gains 9 % low at the bias.)
  saturation_knee_exponent: 8.0
  # ASSUMPTION: supply voltage of the current amplifier; the coil current then slews at
  # (V_max - R I)/L with the coil inductance from the geometry, L = mu0 N^2 A/(2 g) (8.3 mH at the
  # nominal gap). 0 = ideal current source (the paper's model: the current follows the command).
  amplifier_voltage_limit_V: 0.0
  coil_resistance_ohm: 1.0           # ASSUMPTION: coil resistance R (only with a voltage limit)

controller:
  # Eq. 1: v_s = (0.5*x0 + x)*G_s, v_c = 2.5 V - v_s, i_c = G_a*G_c(s)*v_c.
  Kp: 2.3                            # proportional gain (V/V)
  Ki_per_s: 10.0                     # integral gain (1/s)
  Kd_s: 1.4e-3                       # derivative gain (s)
  tau_d_s: 7.0e-5                    # derivative filter time constant (s)
  amplifier_gain_A_per_V: 0.4        # G_a
  setpoint_V: 2.5                    # probe voltage of the centred rotor (eq. 1)
  # ASSUMPTION: sample rate of the digital controller. tau_d = 70 us needs Ts well below it, and
  # the zero-order hold adds a phase lag w*Ts/2 that raises the loop's stiffness: measured on the
  # simulated loop at 400 Hz, k is +5.0 % off eq. 4 at 50 kHz and +3.3 % at 100 kHz (c: -3.1 %,
  # -2.0 %; identified as in tests/physics/test_amb_loop.py). 100 kHz (Ts = 10 us = tau_d/7) keeps
  # eq. 4 within 3.5 % at 50-400 Hz.
  sample_rate_hz: 100000.0
  # ASSUMPTION: differential coils with bias I0 cannot drive a control current above I0 in
  # magnitude (one coil current would become negative): the amplifier saturates at |i_c| = I0.
  current_limit_A: 1.0
  # ASSUMPTION: the point whose lowest pass triggers the power cut (section 4: "when the barycenter
  # of rotor crosses the vertical axis at the lower point"). The relay finds it on the synchronous
  # component of the probe signal (fit over the last revolution; amb_control/relay.py).
  #   probe_centre: the rotor centre the probes see (mean of the two probe planes, eq. 7), i.e. the
  #     geometric centre. The state x of eq. 6 is this point: the unbalance enters eq. 6 as an
  #     applied force, which is the equation of the geometric centre, although the paper calls x
  #     the barycenter. So the paper's simulation cut here. Default.
  #   mass_centre: the barycentre, geometric centre + e_r (cos theta_r, sin theta_r): the paper's
  #     words. Its orbit leads the probe centre's by arg(k + j w c) of eq. 4 for the sampled
  #     controller (41.2 deg, 0.57 ms at 200 Hz), which the controller adds to the fitted phase
  #     (it knows no rotor angle).
  cut_reference: probe_centre

probe:
  # Eddy-current probes at the two sensor planes (the controller's and the DAQ's signal).
  sensitivity_V_per_mm: 20.0         # G_s = 20 kV/m, section 2
  # ASSUMPTION: ideal probes by default (set > 0 to add white noise, rms per channel; the controller,
  # its power-cut trigger and the DAQ all see the noisy signal)
  noise_rms_mV: 0.0
  bandwidth_hz: 0.0                  # ASSUMPTION: 0 = no probe low-pass (ideal)

contact:
  # Rotor - inner race contact, eq. 11: F_n = K_c*delta^(10/9)*(1 + c_f*ddelta/dt).
  stiffness_N_per_m_10_9: 2.4e9      # K_c, "2.4 GN/m" (SI, exponent 10/9), section 3.2
  # ASSUMPTION: the paper prints "0.12" without units. Read as s/m with ddelta/dt in m/s (nearly
  # elastic impacts); the other reading (per mm/s) is 120 s/m and strongly dissipative.
  damping_factor_s_per_m: 0.12
  bore_radius_mm: 6.0                # R_b, inner-race bore radius, Table 2
  mu_dynamic: 0.1                    # mu_d, eq. 14
  mu_static: 0.2                     # mu_s, eq. 16

catcher_bearing:
  inner_race_mass_g: 3.6             # m_i, Table 2
  inner_race_polar_moi_kg_mm2: 0.16  # J_bi, Table 2
  intermediate_race_mass_g: 28.0     # m_o, Table 2
  intermediate_race_polar_moi_kg_mm2: 4.19  # J_bo, Table 2
  # ASSUMPTION: Table 2 gives diametral clearances; the ball-deformation eq. 19 needs the radial
  # one. Harris: radial = diametral / 2. Set false to use the printed value as radial.
  clearance_is_diametral: true

  inner_bearing:                     # 61801 deep-groove ball bearing, two side by side
    bearings_side_by_side: 2         # the "2" of eq. 17 and eq. 21
    balls: 12                        # z_i
    ball_diameter_mm: 2.381          # d_bi
    pitch_diameter_mm: 16.5          # d_pi
    ball_mass_mg: 55.0               # m_bi
    clearance_um: 6.0                # c_ri (diametral, see clearance_is_diametral)
    damping_N_s_per_m: 250.0         # c_bi, per bearing
    static_load_rating_kN: 1.9       # C_si
    # ASSUMPTION: groove conformity f = r_groove / D, not in the paper; standard deep-groove values.
    groove_conformity_inner: 0.52
    groove_conformity_outer: 0.53
    palmgren_f1: 0.0003              # load factor, eq. 21
    palmgren_f0: 1.0                 # lubrication factor, eq. 21
    viscosity_mm2_per_s: 25.0        # nu, eq. 21

  outer_bearing:                     # 61805 deep-groove ball bearing (DDCB second layer)
    bearings_side_by_side: 1
    balls: 15                        # z_o
    ball_diameter_mm: 3.5            # d_bo
    pitch_diameter_mm: 31.0          # d_po
    ball_mass_mg: 180.0              # m_bo = 0.18 g
    clearance_um: 10.0               # c_ro (diametral)
    damping_N_s_per_m: 500.0         # c_bo
    static_load_rating_kN: 4.3       # C_so
    groove_conformity_inner: 0.52    # ASSUMPTION, as above
    groove_conformity_outer: 0.53    # ASSUMPTION, as above
    palmgren_f1: 0.0003              # f_2 of eq. 21
    palmgren_f0: 1.0
    viscosity_mm2_per_s: 25.0

  # ASSUMPTION: Palmgren's load torque (eq. 21) is driven by the rotor contact force F_n, split
  # F_n/2 per inner bearing, as printed; the alternative would be the ball-load resultant.
  palmgren_load: contact_force
  # ASSUMPTION: Palmgren's torques are speed-independent at low speed (a Coulomb-like drag).
  # Their sign follows the relative rotation through tanh(dw / w_s); w_s = 1 rad/s (0.16 Hz)
  # keeps the drag smooth at rest and is negligible at the speeds of a drop.
  drag_regularisation_speed_rad_s: 1.0

materials:
  ball_modulus_GPa: 290.0            # E_b
  ball_poisson: 0.26                 # nu_b
  race_modulus_GPa: 208.0            # E_r
  race_poisson: 0.3                  # nu_r
  density_g_cm3: 7.8                 # steel (the table prints g/cm^2)

thermal:
  # ASSUMPTION (all entries): the paper has no thermal model, only measured temperature rises.
  # Lumped network per catcher bearing: inner race -> (balls) -> intermediate race -> (balls)
  # -> housing -> ambient; for the SDCB the inner bearings sit directly in the housing.
  specific_heat_J_per_kg_K: 460.0    # steel
  housing_mass_g: 250.0              # bearing block share that heats up in the first seconds
  inner_bearing_conductance_W_per_K: 0.15    # inner race <-> intermediate race (or housing)
  outer_bearing_conductance_W_per_K: 0.30    # intermediate race <-> housing
  housing_to_ambient_W_per_K: 0.5            # convection and conduction into the rig frame
  ambient_C: 20.0
  rub_heat_share_to_bearing: 0.5     # eq. 22: half the rub heat goes into the catcher bearing
  # Where drag heat is deposited: half into each of the two races of the bearing that makes it.
  drag_heat_share_to_inner_race: 0.5

# Instruments of the rig's DAQ (daq_node; loaded and validated by amb_daq.params). The probes
# themselves are the plant's `probe:` section: one probe signal feeds controller and DAQ (it has
# no output range: below the 0 V floor of eq. 1, i.e. a journal more than 125 um towards a probe,
# the volts go negative instead of clipping).
# The paper's signal path (section 4, Fig. 10): eddy-current probes, a fibre sensor on the shaft
# and two on "the inner and intermediate races" (t_bi1, t_bo1: the left CB), IR thermometers for
# the inner races; three NI-9215 boards "collect all the sensor signals except the temperature
# signals". The paper's layout is `on_both_catcher_bearings: false` with `through_ni9215: false`.
daq:
  ni9215:
    # Three NI-9215 boards, 4 simultaneously sampled channels each, +-10 V, 16 bit, <= 100 kS/s/ch.
    # ASSUMPTION: the board's maximum, 100 kS/s per channel, which is also the plant's control
    # rate (controller.sample_rate_hz), so every probe sample the controller sees is logged. At
    # other rates the signals are interpolated linearly between plant samples.
    sample_rate_hz: 100000.0
    range_V: 10.0                    # input range +-10 V (NI-9215 data sheet)
    resolution_bits: 16              # SAR ADC, codes -32768..32767
    noise_rms_mV: 0.0                # ASSUMPTION: ADC input noise off (data sheet: ~1 LSB)
    frame_period_ms: 1.0             # ASSUMPTION: one raw frame (batch) per board per 1 ms

  stripe_sensors:
    # Fibre-optic reflective sensors reading black/white stripes; their 0/5 V pulse output is an
    # NI-9215 channel, and the speed is computed from the sampled edges as a LabVIEW loop would.
    stripes_rotor: 8                 # ASSUMPTION: stripes per turn on the shaft
    stripes_inner_race: 8            # ASSUMPTION: stripes per turn on each inner race
    stripes_intermediate_race: 8     # ASSUMPTION: stripes per turn on each intermediate race
    duty_cycle: 0.5                  # ASSUMPTION: reflective share of a stripe pitch
    pulse_high_V: 5.0                # ASSUMPTION: TTL-level detector output
    threshold_V: 2.5                 # edge detection threshold on the sampled pulse
    update_rate_hz: 1000.0           # ASSUMPTION: speed published every 1 ms (sim time)
    window_ms: 5.0                   # ASSUMPTION: speed = edges counted over the last 5 ms ...
    timeout_ms: 100.0                # ... or from the last two edges; 0 rad/s after 100 ms without one
    # ASSUMPTION (sensor count): the paper reads the rotor and one CB's inner and intermediate
    # race (three fibre sensors). The emulation puts one on each race of both CBs as well (five),
    # so that both CBs can be compared with the truth. false = the paper's three (rotor, left inner
    # race, left intermediate race); /daq/speed then names only those.
    on_both_catcher_bearings: true
    # ASSUMPTION (direction): the paper's fibre sensors read one stripe track, which gives the
    # speed but not its sense: /daq/speed velocities are magnitudes (>= 0). true = a second sensor
    # a quarter stripe pitch behind each (a quadrature pair, two channels per sensor; needs
    # 0.25 < duty_cycle < 0.75), and the velocities are signed. Two channels for each of five
    # sensors do not fit the 12 channels: quadrature needs on_both_catcher_bearings: false.
    quadrature: false

  ir_thermometer:
    # Infrared thermometer on each inner race, driven by the plant's lumped thermal model.
    surface_emissivity: 0.95         # ASSUMPTION: measured spot blackened (bare steel ~0.3)
    emissivity_setting: 0.95         # emissivity set on the instrument
    time_constant_ms: 100.0          # ASSUMPTION: first-order lag, 63 % response time
    resolution_C: 0.1                # ASSUMPTION: display/output resolution
    update_rate_hz: 100.0            # ASSUMPTION: reading refreshed (and published) at 100 Hz
    output_low_C: 0.0                # analog output 0 V at this temperature ...
    output_high_C: 100.0             # ... 10 V at this one (linear, sampled by an NI-9215 channel)
    # ASSUMPTION (signal path): the emulation samples the thermometers' analog outputs on NI-9215
    # channels and converts the volts back to degC (the ADC's LSB adds 1.5 mK). false = the paper's
    # path: its boards collect every signal except the temperatures; /daq/temperature then carries
    # the thermometers' own readings and their channels are spare.
    through_ni9215: true

simulation:
  relative_tolerance: 1.0e-6         # integrator error control (rtol)
  method: DOPRI5                     # embedded Runge-Kutta pair: DOPRI5 or BS3
  output_rate_hz: 100000.0           # time-history grid of amb-drop (--save, summaries)
  levitation_s: 0.06                 # time levitated before the cut is armed (settles the whirl)
