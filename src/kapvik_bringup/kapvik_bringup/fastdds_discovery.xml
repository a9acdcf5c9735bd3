<?xml version="1.0" encoding="UTF-8" ?>
<!-- The Fast DDS participant defaults of the processes `kapvik sim` and the tests start
     (kapvik_bringup.graph.isolate_ros_environment, unless FASTRTPS_DEFAULT_PROFILES_FILE is
     set already). rmw_fastrtps takes this profile as its base and sets the transports and
     the discovery range on top of it (ROS_AUTOMATIC_DISCOVERY_RANGE), so only the discovery
     announcements change: every 1 s instead of Fast DDS's 3 s. A pair of participants that
     missed each other's first announcements meets at the next periodic one; at 3 s that came
     while the realtime loop was already running, and the first shared-memory sends it set off
     can sleep 333 ms in Fast DDS's port health check, holding the participant's sends
     (docs/results.md, "Realtime: the loop's timing"). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="kapvik_discovery" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseAnnouncement>
            <sec>1</sec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
