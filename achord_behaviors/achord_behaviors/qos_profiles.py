"""QoS of the topics the behaviours own (data-class profiles: achord_data_reporter.qos)."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

PROPOSALS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE,
                       history=HistoryPolicy.KEEP_LAST, depth=10)
"""goals/proposals: every proposal counts (a withdrawal must not be lost), none is replayed."""
