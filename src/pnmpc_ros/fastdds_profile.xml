<?xml version="1.0" encoding="UTF-8" ?>
<!-- The suite's default Fast DDS participant profile, given to every process of ours through
     FASTRTPS_DEFAULT_PROFILES_FILE unless the user names a profile file of their own
     (pnmpc_ros/ros_env.py). Only discovery is changed; rmw_fastrtps still configures the
     transports for ROS_AUTOMATIC_DISCOVERY_RANGE.

     leaseAnnouncement, 3 s by default: when the first handshake between a newcomer and a
     running participant is missed, the newcomer finds the other at its next periodic
     announcement. With the defaults that took over 1 s in 5 of 10 trials on an idle machine
     here, up to 2.6 s (python scripts/bench_discovery.py with 10 trials), and on a loaded
     machine more than the start script's 3.5 s look for a suite already running (a second
     suite started beside the first, CI 2026-12-24). At 0.5 s: at most 0.6 s in 10 of 10. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="pnmpc_participant" is_default_profile="true">
      <rtps>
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
