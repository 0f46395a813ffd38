<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS transports of the closed bench (the default; docs/bench.md, "Network"). Every participant of
  a process that loads this file listens and sends on the loopback interface and on shared
  memory only, so no host elsewhere can reach it - not even a node that names this machine's
  address in ROS_STATIC_PEERS. Discovery stays on the machine through
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, which is always set beside this file.

  amb-bench, the launch file and the Makefile select it with FASTRTPS_DEFAULT_PROFILES_FILE (read
  by Fast DDS 2.x, ROS 2 Jazzy) and FASTDDS_DEFAULT_PROFILES_FILE (Fast DDS 3.x), and leave it out
  when the bench is opened on purpose (another discovery range, or a peer in ROS_STATIC_PEERS).

  How it combines with rmw_fastrtps (Jazzy, 8.4) in LOCALHOST mode: the rmw appends its own
  shared-memory and UDPv4 transports after the ones below. Ours are registered first, so
  - our UDPv4 binds the participant's ports on 127.0.0.1 first and the rmw's UDPv4 (all
    interfaces) cannot bind them: it keeps send sockets only, and nothing arriving on another
    interface is read (checked with `ss -ulpn` in a network namespace, see
    tests/faults/test_network.py);
  - our shared memory transport is the first to select a local reader's locators, so the lockstep
    loop between the processes still runs over shared memory, not over UDP.
  maxInitialPeersRange 32: the number of participants per machine that the localhost initial
  peer reaches (the value the rmw uses for LOCALHOST; Fast DDS's default of 4 is too few for the
  bench's nodes, a recorder and the tools).
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>amb_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>amb_loopback_udp</transport_id>
        <type>UDPv4</type>
        <maxInitialPeersRange>32</maxInitialPeersRange>
        <interfaces>
          <allowlist>
            <interface name="127.0.0.1"/>
          </allowlist>
        </interfaces>
      </transport_descriptor>
    </transport_descriptors>

    <participant profile_name="amb_bench_localhost" is_default_profile="true">
      <rtps>
        <useBuiltinTransports>false</useBuiltinTransports>
        <userTransports>
          <transport_id>amb_shm</transport_id>
          <transport_id>amb_loopback_udp</transport_id>
        </userTransports>
      </rtps>
    </participant>

    <!-- Reliable writers announce what they sent every 0.1 s (Fast DDS default 3 s): a loop sample or
         reply dropped while a process did not run (a shared memory port not read in time) is repaired
         within ~0.1 s instead of ~3 s, far below controller_timeout_s (issue 19 item 1). -->
    <data_writer profile_name="amb_bench_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>100000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
