# Instruments of the rig's data acquisition (daq_node), proposed as section `daq:` of
# sim_node/amb_plant/params/paper.yaml. Units are in the key names; amb_daq.params converts to SI
# once, at load, and names key, value and accepted range when a value is refused.
# The eddy-current probes themselves (20 V/mm, 2.5 V at the centre, noise, bandwidth) are the
# plant's `probe:` section: one probe signal feeds both the controller and the DAQ.
# Entries marked ASSUMPTION are not in the paper (section 4 and 10 only name the instruments).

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
    # Fiber-optic reflective sensors reading black/white stripes; their 0/5 V pulse output is an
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

  ir_thermometer:
    # Infrared thermometer on each inner race, driven by the plant's lumped thermal model.
    surface_emissivity: 0.95         # ASSUMPTION: measured spot blackened (bare steel ~0.3)
    emissivity_setting: 0.95         # emissivity set on the instrument
    time_constant_ms: 100.0          # ASSUMPTION: first-order lag, 63 % response time
    resolution_C: 0.1                # ASSUMPTION: display/output resolution
    update_rate_hz: 100.0            # ASSUMPTION: reading refreshed (and published) at 100 Hz
    output_low_C: 0.0                # analog output 0 V at this temperature ...
    output_high_C: 100.0             # ... 10 V at this one (linear, sampled by an NI-9215 channel)
