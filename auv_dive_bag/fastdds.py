"""Fast DDS settings of the bag tools' own writers (player topics, recorder diagnostics).

Fast DDS sends a reliable writer's heartbeat, which reliable readers answer with an
acknowledgement, every 3 s by default, so ``Publisher.wait_for_all_acked`` takes up to 3 s
even on loopback. The bag tools wait for acknowledgements (the player's ``wait_for_ack``,
the recorder's ERROR status before it exits), so their writers get a 5 ms heartbeat: the
acknowledgement then comes within ~10 ms. A writer with nothing unacknowledged sends no
heartbeat, so an idle writer costs nothing.
"""
from __future__ import annotations

import os
from pathlib import Path

#: default data-writer profile: heartbeat every 5 ms
HEARTBEAT_PROFILE = """<?xml version="1.0" encoding="UTF-8"?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="auv_dive_bag_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>5000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
"""
PROFILE_VARS = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')


def use_fast_heartbeat(tmpdir: str) -> Path | None:
    """Give this process's Fast DDS writers a 5 ms heartbeat (call before rclpy.init).

    Nothing is changed when the user set a Fast DDS profiles file or another RMW.
    Returns the profile written (remove it after the node exists), or None.
    """
    if any(os.environ.get(v) for v in PROFILE_VARS):
        return None
    if os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') != 'rmw_fastrtps_cpp':
        return None
    path = Path(tmpdir) / 'auv_dive_bag_fastdds.xml'
    path.write_text(HEARTBEAT_PROFILE, encoding='utf8')
    os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(path)
    return path
