<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS (rmw_fastrtps_cpp, Jazzy: Fast DDS 2.14) profile for every node when
     DIA10_FASTDDS_PROFILE=udp: UDPv4 only, nothing in /dev/shm, with 4 MB socket buffers
     so that depth images and raw clouds cross whole. Needs net.core.rmem_max and
     net.core.wmem_max of at least 4 MB (sysctl); a perception node warns at start-up when
     the kernel caps the buffers below that. nodes/_fastdds.py; docs/transport.md. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>dia10_udp</transport_id>
      <type>UDPv4</type>
      <!-- 4 MB socket buffers (the kernel caps them at net.core.wmem_max / rmem_max): room
           for a whole 640 x 480 depth image or raw cloud in flight, so that UDP carries the
           perception messages whole (docs/transport.md). -->
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="dia10_udp" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>dia10_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
