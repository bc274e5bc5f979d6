<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for full-resolution clouds (640 x 480 = 3.7 MB per message) on one host.

  Fast DDS's default shared-memory segment is 512 KB. A 3.7 MB cloud fills it, and small messages
  still queued in it (a 100 Hz pose) are overwritten before the reader takes them: with reliable
  QoS they are lost for good once the writer's history (depth 10) has moved on.
  `modal-servo bench --record`, 640 x 480 clouds at 15 Hz + poses at 100 Hz for 30 s:
  default transports 5-12 of 3,000 poses lost; with this profile 0 of 3,450 messages.

  Use it for the camera driver, servo_node and bag_recorder alike:
    export FASTRTPS_DEFAULT_PROFILES_FILE=$(ros2 pkg prefix modal_servo)/share/modal_servo/config/fastdds_large_clouds.xml
  UDP is limited to 127.0.0.1 (a same-host cell, like ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST);
  for a camera on another host, remove the interfaceWhiteList.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>shm_64mb</transport_id>
      <type>SHM</type>
      <segment_size>67108864</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>udp_localhost</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="modal_servo_large_clouds" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>shm_64mb</transport_id>
        <transport_id>udp_localhost</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
