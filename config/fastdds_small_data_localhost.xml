<?xml version="1.0" encoding="UTF-8"?>
<!-- config/fastdds_small_data.xml for ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: the same
     transport (UDPv4 only, no shared memory) with discovery held to this host.

     Under LOCALHOST, rmw_fastrtps_cpp (Jazzy) appends its own shared-memory transport and a
     second UDPv4 transport to whatever the profile gives, so a participant meant to be
     UDP-only would open shared-memory ports after all. The package therefore asks rmw for
     SYSTEM_DEFAULT (rmw then leaves the profile alone) and does here what rmw would have
     done for LOCALHOST: no multicast discovery, a unicast discovery locator and an initial
     peer on 127.0.0.1, the well-known ports of up to 32 participants on this host probed
     (maxInitialPeersRange, as rmw sets it), and the sockets held to the loopback interface.
     nodes/_fastdds.py picks this file; docs/transport.md. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>dia10_udp_localhost</transport_id>
      <type>UDPv4</type>
      <!-- 4 MB socket buffers (the kernel caps them at net.core.wmem_max / rmem_max): room
           for a whole 640 x 480 depth image or raw cloud in flight, so that the same
           profile carries the perception messages over UDP too when every node is given it
           (DIA10_FASTDDS_PROFILE=udp; docs/transport.md). -->
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
      <maxInitialPeersRange>32</maxInitialPeersRange>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="dia10_small_data_localhost" is_default_profile="true">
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
