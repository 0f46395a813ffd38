"""amb_ros: the ROS 2 helpers every bench node shares (rclpy allowed, no physics).

``rosparams`` (parameter tables with full descriptors, start-up and run-time checks, the shared
``physics_file``/``physics_overrides`` pair), ``lockstep`` (the hardware-in-the-loop contract:
topic names, message layouts, QoS, the executor-free inbox), ``diagnostics`` (/diagnostics
builder) and ``runner`` (the nodes' shared ``main()`` and exit codes).
"""
