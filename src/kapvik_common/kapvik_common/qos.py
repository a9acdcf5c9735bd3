"""The QoS profiles of the Kapvik graph, in one place (docs/architecture.md, "Topics").

LOOP_QOS: every topic of the control loop. Lockstep needs every message of the ring, so
  reliable; volatile (a late joiner wants the next tick, not old ones); depth 10 absorbs
  bursts.
LATCHED_QOS: state that a late joiner needs at once (/robot_description,
  /planned_trajectory, /planner/status): reliable, transient local, depth 1.
SERVICE_QOS: the planner's services. rclpy's default keeps the last 10 requests (and
  responses): a client sending faster than the executor answers (100 requests/s while
  the node is busy) lost the oldest ones without a word. Depth 100 queues such a burst;
  a client should use it too, or its responses can be dropped the same way.
"""

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

LOOP_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
SERVICE_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
