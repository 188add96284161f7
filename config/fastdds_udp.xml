<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS profile for a graph spread over several computers on one LAN (loaded through
     FASTRTPS_DEFAULT_PROFILES_FILE; with ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET). UDP only: shared memory is left
     out, so that two programs on one host (or in two network namespaces, as the two-hosts test runs them) talk
     exactly as two machines do. Larger socket buffers keep bursts of detections and events from being dropped by
     the kernel; camera images should not cross the link raw (see README: the graph on several computers). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>poulbot_lan_udp</transport_id>
      <type>UDPv4</type>
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="poulbot_lan_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>poulbot_lan_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>10</count>
            <period><sec>0</sec><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
