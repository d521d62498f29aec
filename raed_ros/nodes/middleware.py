"""
Fast DDS settings the graph needs: buffers that hold a whole batch.

With Fast DDS's defaults (512 KB shared-memory segment per participant), the
results of one AURORA batch (256 episodes, ~2.4 MB) overflow the reader's
segment; the dropped samples are recovered only at the writer's next
heartbeat, about a second later, which cost the graph ~1 s per iteration here.
Each node therefore starts with the profile below (32 MB shared memory, 8 MB
UDP buffers) unless the user set a Fast DDS profile file of their own.

With these transports a new participant was often discovered only at a peer's
next periodic announcement (every 3 s by default): measured here, a node
waited 0.06-2.9 s (mostly ~2.5 s) for its peers' endpoints, and a graph's
start-up with it. The profile announces every 100 ms instead (0.15-0.21 s
measured); a few hundred bytes per participant and announcement.
"""

import hashlib
import os
import pathlib
import tempfile

PROFILE_ENV = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>raed_shm</transport_id>
      <type>SHM</type>
      <segment_size>33554432</segment_size>
      <port_queue_capacity>4096</port_queue_capacity>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>raed_udp</transport_id>
      <type>UDPv4</type>
      <sendBufferSize>8388608</sendBufferSize>
      <receiveBufferSize>8388608</receiveBufferSize>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="raed_ros_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>raed_shm</transport_id>
        <transport_id>raed_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <discovery_config>
          <leaseAnnouncement>
            <sec>0</sec>
            <nanosec>100000000</nanosec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
"""


def use_batch_profile(environ=os.environ):
    """
    Point Fast DDS at the batch profile unless a profile or another RMW is configured.

    Returns the profile path in use, or None when left alone. Call before
    ``rclpy.init``.
    """
    if any(environ.get(name) for name in PROFILE_ENV):
        return None
    if environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') != 'rmw_fastrtps_cpp':
        return None
    digest = hashlib.sha256(PROFILE.encode()).hexdigest()[:12]
    path = pathlib.Path(tempfile.gettempdir()) / f'raed_ros_fastdds_{digest}.xml'
    if not path.is_file():
        handle, temporary = tempfile.mkstemp(dir=path.parent, suffix='.xml')
        with os.fdopen(handle, 'w') as stream:
            stream.write(PROFILE)
        os.replace(temporary, path)
    environ[PROFILE_ENV[0]] = str(path)
    return str(path)
