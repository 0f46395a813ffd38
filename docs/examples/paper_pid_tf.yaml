# The paper's PID written as a controller file (amb_control.lti): maps v_c = setpoint - v_s (V) to the
# control current i_c (A), the amplifier gain included: 0.4 (2.3 + 10/s + 1.4e-3 s/(1 + 7e-5 s)).
# docs/qualification.md explains every entry; amb-qualify --controller docs/examples/paper_pid_tf.yaml
# measures it, controller_node runs it with controller_type: transfer_function.
type: transfer_function
domain: s
discretisation: tustin
num: [6.244e-4, 0.9203, 4.0]
den: [7.0e-5, 1.0, 0.0]
channels: all
