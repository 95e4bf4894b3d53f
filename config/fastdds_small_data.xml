<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS (rmw_fastrtps_cpp, Jazzy: Fast DDS 2.14) profile for the nodes that move no
     large message: the controller, hsc_bridge, mock_robot and mock_nx100.

     UDPv4 only, no shared memory. Their messages are small (joint states and commands at
     500 Hz, obstacle points of a few tens of kB at 30 Hz) and cross loopback UDP in well
     under a millisecond. Without shared memory, a process killed while it pushes a sample
     cannot leave a shared-memory port locked for the others (docs/transport.md): the
     500 Hz writers were the ones a SIGKILL most often caught inside that lock.
     Fast DDS uses shared memory only between two participants that both have it, so the
     perception nodes (config/fastdds_large_data.xml) still share their images and clouds.

     The dia10_avoidance nodes load this file themselves unless FASTRTPS_DEFAULT_PROFILES_FILE
     or FASTDDS_DEFAULT_PROFILES_FILE is set (nodes/_fastdds.py; docs/transport.md). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>dia10_udp</transport_id>
      <type>UDPv4</type>
      <!-- 4 MB socket buffers (the kernel caps them at net.core.wmem_max / rmem_max): room
           for a whole 640 x 480 depth image or raw cloud in flight, so that the same
           profile carries the perception messages over UDP too when every node is given it
           (DIA10_FASTDDS_PROFILE=udp; docs/transport.md). -->
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="dia10_small_data" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>dia10_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
