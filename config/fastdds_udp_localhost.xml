<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS (rmw_fastrtps_cpp, Jazzy: Fast DDS 2.14) profile for every node when
     DIA10_FASTDDS_PROFILE=udp: UDPv4 only, nothing in /dev/shm, with 4 MB socket buffers
     so that depth images and raw clouds cross whole. Needs net.core.rmem_max and
     net.core.wmem_max of at least 4 MB (sysctl); a perception node warns at start-up when
     the kernel caps the buffers below that. Discovery held to this host, as in
     config/fastdds_small_data_localhost.xml. nodes/_fastdds.py; docs/transport.md. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>dia10_udp_localhost</transport_id>
      <type>UDPv4</type>
      <!-- 4 MB socket buffers (the kernel caps them at net.core.wmem_max / rmem_max): room
           for a whole 640 x 480 depth image or raw cloud in flight, so that UDP carries the
           perception messages whole (docs/transport.md). -->
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
      <maxInitialPeersRange>32</maxInitialPeersRange>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="dia10_udp_localhost" is_default_profile="true">
    <rtps>
      <builtin>
        <metatrafficUnicastLocatorList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </initialPeersList>
      </builtin>
      <userTransports>
        <transport_id>dia10_udp_localhost</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
