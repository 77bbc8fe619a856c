"""
TF without tf2_ros: tf2_msgs/TFMessage on ``/tf`` and ``/tf_static`` to and from SE(2) poses.

There is no tf2_ros wheel, so the nodes publish and read the messages themselves, with tf2_ros's
QoS: ``/tf`` reliable, volatile, keep-last 100; ``/tf_static`` reliable and transient-local (a
late subscriber gets the static transforms). A transform is planar here, as every pose of this
package: z, roll and pitch are 0 on the way out; on the way in z is ignored and the rotation
gives its yaw (:func:`neurodyn_nav.core.quaternion.yaw_from_quaternion`). Frame names lose the
leading slash of ROS 1 (tf2 frames have none). The pose maths (compose, inverse) is the core's
(:mod:`neurodyn_nav.core.pose`). docs/ros.md, "TF".

tf2_msgs is no PyPI wheel of ROS 2 Jazzy either: ``make build`` builds it from ``interfaces/``
where it is missing. Without it :data:`AVAILABLE` is False and the nodes say so.
"""

import math

from geometry_msgs.msg import TransformStamped
from neurodyn_nav.core.quaternion import quaternion_from_yaw, yaw_from_quaternion
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

try:
    from tf2_msgs.msg import TFMessage
except ImportError:  # pragma: no cover - a workspace built without interfaces/
    TFMessage = None

#: Whether tf2_msgs could be imported (TF can be published and read).
AVAILABLE = TFMessage is not None
#: ``/tf``: tf2_ros's DynamicBroadcasterQoS and DynamicListenerQoS.
TF_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
#: ``/tf_static``, subscribed: tf2_ros's StaticListenerQoS (its broadcaster keeps the last one).
TF_STATIC_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: The identity transform (x, y, yaw).
IDENTITY = (0.0, 0.0, 0.0)


def frame(name: str) -> str:
    """Return a frame name as tf2 spells it: without the leading slash of ROS 1."""
    return str(name).lstrip('/')


def transform_to_msg(pose, *, parent: str, child: str, stamp) -> TransformStamped:
    """Return the TransformStamped ``parent -> child`` of the planar ``pose`` (x, y, yaw)."""
    x, y, yaw = pose
    msg = TransformStamped()
    msg.header.frame_id = frame(parent)
    msg.header.stamp = stamp
    msg.child_frame_id = frame(child)
    msg.transform.translation.x = float(x)
    msg.transform.translation.y = float(y)
    q = msg.transform.rotation
    q.x, q.y, q.z, q.w = quaternion_from_yaw(float(yaw))
    return msg


def tf_message(*transforms) -> 'TFMessage':
    """Return a TFMessage of the TransformStamped ``transforms``."""
    if not AVAILABLE:
        raise RuntimeError('tf2_msgs is not installed: no TF (make build builds it from '
                           'interfaces/)')
    return TFMessage(transforms=list(transforms))


def transform_from_msg(msg: TransformStamped) -> tuple:
    """
    Return ``(parent, child, (x, y, yaw))`` of a TransformStamped (planar: z is ignored).

    :raises ValueError: if a component is not finite, the rotation is the all-zero quaternion,
        or a frame name is empty.
    """
    parent, child = frame(msg.header.frame_id), frame(msg.child_frame_id)
    if not parent or not child:
        raise ValueError(f'transform {parent!r} -> {child!r} has an empty frame name')
    t, q = msg.transform.translation, msg.transform.rotation
    if not all(math.isfinite(v) for v in (t.x, t.y, t.z)):
        raise ValueError(f'translation ({t.x}, {t.y}, {t.z}) is not finite')
    yaw = yaw_from_quaternion(q.x, q.y, q.z, q.w)
    if yaw is None:
        raise ValueError('rotation is the all-zero quaternion')
    return parent, child, (float(t.x), float(t.y), yaw)
