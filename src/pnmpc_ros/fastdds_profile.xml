<?xml version="1.0" encoding="UTF-8" ?>
<!-- The suite's default Fast DDS participant profile, given to every process of ours through
     FASTRTPS_DEFAULT_PROFILES_FILE unless the user names a profile file of their own
     (pnmpc_ros/ros_env.py). Only discovery is changed; rmw_fastrtps still configures the
     transports for ROS_AUTOMATIC_DISCOVERY_RANGE.

     leaseAnnouncement, 3 s by default: a participant that misses the first handshake with a
     newcomer (4 of 20 trials on an idle machine here) finds it at its next periodic announcement. At
     3 s that cost 2.5 s of discovery, and on a loaded machine more than the start script's
     3.5 s look for a suite already running (a second suite started beside the first, CI
     2026-12-24). At 0.5 s, at most about half a second (scripts/bench_discovery.py). -->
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
