# The bench's one ROS parameters file: the three nodes, the paper's defaults.
# Physics (rotor, AMB, catcher bearings, probe chain, controller gains) comes from
# amb_common/amb_params/paper.yaml, the single source of the paper's numbers: the nodes take their
# defaults from it, and this file does not repeat them (tests/ros/test_params.py checks that). Every key is declared by its node with a descriptor (type, range, unit):
# a bad value stops the node with one line naming the parameter, the value and the range.
/**:
  ros__parameters:
    use_sim_time: true            # sim_node publishes /clock; everyone follows it
    physics_file: ""              # "" = amb_params/paper.yaml (the paper)
    physics_overrides: [""]       # e.g. ["contact.mu_dynamic=0.05"]; [""] = none
    # sample_rate_hz: control sample rate of plant and controller; unset = paper.yaml
    # controller.sample_rate_hz (justified there against tau_d = 70 us). Set it here for both nodes.

/**/sim_node:
  ros__parameters:
    catcher: ddcb                 # ddcb | sdcb (read-only: restart the plant to change it)
    seed: 0                       # unknown initial cage angles and rotor phase
    mode: lockstep                # lockstep | free_run
    controller_placement: external   # external (controller_node, HIL) | embedded (same PID in-process)
    command_delay_samples: 0
    controller_timeout_s: 1.0     # wall clock, per sample
    startup_timeout_s: 120.0      # wall clock, first command
    timeout_action: power_loss    # power_loss | wait | shutdown
    real_time_factor: 0.02        # free run / after a controller timeout
    clock_period_s: 0.001
    truth_period_s: 0.001         # truth/signals batch period (one row per control sample)
    state_period_s: 0.001         # joint states, contact wrenches, journal positions
    duration_s: 0.0               # 0 = run until stopped
    # command_current_limit_A: refuse commands above it; unset = paper.yaml
    # amb.command_current_limit_per_bias x amb.bias_current_A (= I0 = 1 A, where eq. 2's linear law ends)
    startup_subscribers: 0        # lockstep: wait for this many sensor_voltage readers before sample 0
    startup_recorders: 0          # every mode: wait for this many truth/loop readers (recorders) before sample 0; amb-bench and the launch file (daq:=true) set 1 with daq_node

/**/controller_node:
  ros__parameters:
    controller_type: pid          # pid (the paper's, gains below) | transfer_function | state_space
    controller_file: ""           # the law of transfer_function / state_space (docs/qualification.md)
    # PID gains and amplifier: defaults from paper.yaml (controller.*, amb.bias_current_A); set
    # them here only to depart from the paper, e.g.
    #   kp: 2.3                     # V/V      ki_per_s: 10.0   # 1/s     kd_s: 0.0014   # s
    #   tau_d_s: 7.0e-5             # s        amplifier_gain_A_per_V: 0.4             # A/V
    #   setpoint_V: 2.5             # V        current_limit_A: 1.0   # A, <= bias_current_A
    immediate_cut: false          # false = cut at the next pass of the lowest orbit point (the paper)
    fail_timeout_s: 10.0
    restore_timeout_s: 60.0
    levitated_fraction: 0.3
    levitated_window_s: 0.02
    levitated_settle: 0.05
    auto_fail_at_s: 0.0           # 0 = fail only by the service; > 0 = scripted cut request at this sim time
    integral_preload: true
