<?xml version="1.0" encoding="UTF-8"?>
<!-- config/fastdds_large_data.xml for ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: the same
     transports (shared memory with a 64 MB segment, and UDPv4) with discovery held to this
     host.

     Under LOCALHOST, rmw_fastrtps_cpp (Jazzy) appends its own shared-memory transport (a
     0.5 MB segment) and a second UDPv4 transport to whatever the profile gives: two
     shared-memory transports in one participant then compete for the same port files
     ("Failed init_port fastrtps_port... open_and_lock_file failed"). The package therefore
     asks rmw for SYSTEM_DEFAULT (rmw then leaves the profile alone) and does here what rmw
     would have done for LOCALHOST: no multicast discovery, a unicast discovery locator and
     an initial peer on 127.0.0.1, the well-known ports of up to 32 participants on this
     host probed (maxInitialPeersRange, as rmw sets it), and the UDP sockets held to the
     loopback interface. nodes/_fastdds.py picks this file; docs/transport.md. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>dia10_shm_large</transport_id>
      <type>SHM</type>
      <segment_size>67108864</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>dia10_udp_localhost</transport_id>
      <type>UDPv4</type>
      <maxInitialPeersRange>32</maxInitialPeersRange>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="dia10_large_data_localhost" is_default_profile="true">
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
        <transport_id>dia10_shm_large</transport_id>
        <transport_id>dia10_udp_localhost</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
