"""The Fast DDS batch profile is used by default and never overrides a user's choice."""

import pathlib
import xml.etree.ElementTree as ElementTree

from raed_ros.nodes import middleware


def test_profile_is_written_and_selected_when_nothing_is_configured():
    environ = {}
    path = middleware.use_batch_profile(environ)
    assert environ['FASTRTPS_DEFAULT_PROFILES_FILE'] == path
    root = ElementTree.fromstring(pathlib.Path(path).read_text())
    sizes = [int(e.text) for e in root.iter() if e.tag.endswith('segment_size')]
    assert sizes and sizes[0] >= 8 * 2 ** 20     # a batch of results (~2.4 MB) fits
    # Peers are found within a fraction of a second, not at the 3 s default announcement.
    (lease,) = [e for e in root.iter() if e.tag.endswith('leaseAnnouncement')]
    period = {child.tag.rpartition('}')[2]: int(child.text) for child in lease}
    assert period['sec'] + period['nanosec'] * 1e-9 <= 0.25


def test_users_profile_or_other_middleware_is_left_alone():
    for environ in ({'FASTRTPS_DEFAULT_PROFILES_FILE': '/mine.xml'},
                    {'FASTDDS_DEFAULT_PROFILES_FILE': '/mine.xml'},
                    {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}):
        before = dict(environ)
        assert middleware.use_batch_profile(environ) is None
        assert environ == before
