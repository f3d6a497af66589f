<?xml version="1.0" encoding="UTF-8" ?>
<!--
  The Fast DDS profile every node of a heli-sil graph loads (FASTRTPS_DEFAULT_PROFILES_FILE,
  set by the orchestrator unless the user set one; heli_sil.ros.dds).

  Why: a reliable reader that misses a DATA message (a receive buffer overflowed while its
  process was not scheduled: 2 cores, 5 processes, 1500 samples/s in lockstep) holds every
  later sample back until the gap is repaired, and Fast DDS repairs it when the writer's next
  HEARTBEAT comes: by default every 3 s. Bags of a scheduled swap then ended without the
  commands held back (measurements: docs/graph.md, "What the start waits for, and the DDS
  profile"). Only timing settings: every QoS policy stays what ROS sets.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="heli_sil_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
