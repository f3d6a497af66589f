<?xml version="1.0" encoding="UTF-8" ?>
<!--
  The Fast DDS profile of heli-sil's inspection tools (topic, node, param, diagnostics, swap):
  heli_sil.ros.discovery.InspectionNode sets FASTRTPS_DEFAULT_PROFILES_FILE to it, unless the
  user set one, with ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT (rmw's LOCALHOST would put
  shared memory back).

  Why: a tool reached over shared memory holds the graph's writers up. A writer that meets a
  new reader on this machine opens that participant's shared-memory port and checks it is
  alive; a tool that is starting, or niced behind a busy loop, answers late, and the writer
  (the plant's /joint_states, the controller's /voltages) waits: measured beside a real-time
  run, 320-670 ms stalls and 12-39 samples at 0 V when three tools joined. Over UDP a writer
  sends a datagram and goes on: the same bursts, 0 samples at 0 V (README, "Looking at a
  real-time run without starving it"). Discovery stays on this machine: loopback only, with
  the graph's localhost peers. The writers' timing is the graph's (fastdds_profile.xml).
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>heli_sil_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="heli_sil_inspection" is_default_profile="true">
      <rtps>
        <builtin>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
        </builtin>
        <userTransports><transport_id>heli_sil_udp_loopback</transport_id></userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
    <data_writer profile_name="heli_sil_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
