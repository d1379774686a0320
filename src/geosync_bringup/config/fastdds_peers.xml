<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile for running geosync across hosts: discovery by initial peers only, no
  multicast, UDPv4 only (no shared memory). Every process on every host uses the same file:

    export ROS_DOMAIN_ID=42                               # the same on every host
    export ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT   # let this profile decide discovery
    export FASTRTPS_DEFAULT_PROFILES_FILE=/path/to/fastdds_peers.xml

  Replace the two addresses of initialPeersList by your hosts' addresses (one <locator> per
  host, this host included, so that its own processes find each other too). A locator
  without a port stands for the discovery ports of participants 0 .. maxInitialPeersRange-1
  of the domain (RTPS well-known ports: discovery 7400 + 250 * domain + 10 + 2 * participant,
  data one above): keep maxInitialPeersRange (16 here) at least the number of ROS processes
  (one participant each) on the busiest host, and these UDP ports open between the hosts.
  The suite test test/test_pipeline_hosts.py runs two network namespaces with exactly these
  addresses (10.77.0.1 and 10.77.0.2).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>geosync_udpv4</transport_id>
      <type>UDPv4</type>
      <maxInitialPeersRange>16</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="geosync_initial_peers" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>geosync_udpv4</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <!-- a unicast discovery locator (any interface, the well-known port) and no multicast
             one: multicast is never used -->
        <metatrafficUnicastLocatorList>
          <locator>
            <udpv4/>
          </locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator>
            <udpv4>
              <address>10.77.0.1</address>
            </udpv4>
          </locator>
          <locator>
            <udpv4>
              <address>10.77.0.2</address>
            </udpv4>
          </locator>
        </initialPeersList>
      </builtin>
    </rtps>
  </participant>
</profiles>
