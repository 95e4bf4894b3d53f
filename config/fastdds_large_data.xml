<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS (rmw_fastrtps_cpp, Jazzy: Fast DDS 2.14) profile for the perception messages.

     A 640 x 480 depth image is 0.6 MB and its raw cloud up to 3.7 MB; the default
     shared-memory segment (0.5 MB) cannot hold either, so they would go over fragmented UDP,
     and a best-effort reader (sensor-data QoS) loses a whole sample whenever one fragment is
     lost: measured, 250-294 of 300 frames at 30 Hz. A 64 MB segment holds the publishers'
     history (keep-last 5 of 3.7 MB) with room to spare; only the pages used are resident.
     UDPv4 stays for discovery and for other hosts.

     The dia10_avoidance nodes load this file themselves unless FASTRTPS_DEFAULT_PROFILES_FILE
     or FASTDDS_DEFAULT_PROFILES_FILE is set (nodes/_fastdds.py; docs/perception.md). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>dia10_shm_large</transport_id>
      <type>SHM</type>
      <segment_size>67108864</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>dia10_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="dia10_large_data" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>dia10_shm_large</transport_id>
        <transport_id>dia10_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
