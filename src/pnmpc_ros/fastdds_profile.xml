<?xml version="1.0" encoding="UTF-8" ?>
<!-- The suite's default Fast DDS participant profile, given to every process of ours through
     FASTRTPS_DEFAULT_PROFILES_FILE unless the user names a profile file of their own
     (pnmpc_ros/ros_env.py). rmw_fastrtps still sets up the transports for
     ROS_AUTOMATIC_DISCOVERY_RANGE; this changes two things (docs/reliability.md).

     leaseAnnouncement, 3 s by default: when the first handshake between a newcomer and a
     running participant is missed, the newcomer finds the other at its next periodic
     announcement. With the defaults that took over 1 s in 5 of 10 trials on an idle machine
     here, up to 2.6 s (python scripts/bench_discovery.py with 10 trials), and on a loaded
     machine more than the start script's 3.5 s look for a suite already running (a second
     suite started beside the first, CI 2026-12-24). At 0.5 s: at most 0.6 s in 10 of 10.

     defaultUnicastLocatorList, UDPv4 on every interface (Fast DDS's default, less its
     shared-memory locator): others send our user data over UDP, so no process of ours opens a
     shared-memory port. Opening one, Fast DDS's port check can sleep 333 ms, and it does so
     holding the participant's send lock: a reader matched during a run froze every publish of
     the plant for that long (start-up stalls of 83-650 ms in about one split run in three;
     none since, and the loop's misses and latency no worse: docs/performance.md, "User data
     over UDP"). -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="pnmpc_participant" is_default_profile="true">
      <rtps>
        <defaultUnicastLocatorList>
          <locator>
            <udpv4/>
          </locator>
        </defaultUnicastLocatorList>
        <builtin>
          <discovery_config>
            <leaseAnnouncement>
              <sec>0</sec>
              <nanosec>500000000</nanosec>
            </leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
