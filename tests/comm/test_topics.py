"""The one topic table (``pronghorn.topics.TOPICS``): every type known, the same in every writer."""

from pronghorn.comm.messages import STATUS, typestore
from pronghorn.comm.topics import msgdef
from pronghorn.record import mcap_format
from pronghorn.robot import recording_schema
from pronghorn.topics import TOPICS


def test_every_topic_type_is_known_and_has_a_schema():
    ts = typestore()
    for topic in TOPICS.values():
        assert topic.type in ts.types, topic
        assert msgdef(topic.type), topic
    assert TOPICS["/status"].type == STATUS


def test_both_recorders_use_the_tables_names_and_types():
    for module in (mcap_format, recording_schema):
        for name in ("TOPIC_JOINT_STATES", "TOPIC_ODOM", "TOPIC_ODOM", "TOPIC_TF", "TOPIC_TF_STATIC"):
            topic = getattr(module, name, None)
            if topic is not None:
                assert topic in TOPICS, (module.__name__, name, topic)
    assert mcap_format.ODOMETRY == recording_schema.ODOMETRY == TOPICS["/odom"].type
    assert mcap_format.TF == recording_schema.TF == TOPICS["/tf"].type
