"""Foxglove's 3D scene schemas as ROS 2 messages (the `foxglove_msgs` package), for rosbags.

Foxglove's 3D panel draws a `foxglove_msgs/msg/SceneUpdate` in any of its encodings; as
ros2msg text and CDR, a log holding one stays a ROS 2 recording that rosbags, `ros2 bag` and
mcap_ros2 read like any other (the protobuf `foxglove.SceneUpdate` would not: rosbags decodes
every schema of an MCAP as ros2msg text). The definitions below are the fields of Foxglove's
published schemas (docs.foxglove.dev, message schemas: SceneUpdate, SceneEntity and the
primitives), in their order; geometry_msgs and builtin_interfaces come from rosbags' store.
`register(store)` adds them to a rosbags typestore.
"""

from __future__ import annotations

SCENE_UPDATE = "foxglove_msgs/msg/SceneUpdate"

DEFINITIONS = {
    "Color": "float64 r\nfloat64 g\nfloat64 b\nfloat64 a\n",
    "KeyValuePair": "string key\nstring value\n",
    "ArrowPrimitive": "geometry_msgs/Pose pose\nfloat64 shaft_length\nfloat64 shaft_diameter\nfloat64 head_length\n"
                      "float64 head_diameter\nfoxglove_msgs/Color color\n",
    "CubePrimitive": "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 size\nfoxglove_msgs/Color color\n",
    "SpherePrimitive": "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 size\nfoxglove_msgs/Color color\n",
    "CylinderPrimitive": "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 size\nfloat64 bottom_scale\nfloat64 top_scale\n"
                         "foxglove_msgs/Color color\n",
    "LinePrimitive": "uint8 LINE_STRIP=0\nuint8 LINE_LOOP=1\nuint8 LINE_LIST=2\nuint8 type\ngeometry_msgs/Pose pose\n"
                     "float64 thickness\nbool scale_invariant\ngeometry_msgs/Point[] points\nfoxglove_msgs/Color color\n"
                     "foxglove_msgs/Color[] colors\nuint32[] indices\n",
    "TriangleListPrimitive": "geometry_msgs/Pose pose\ngeometry_msgs/Point[] points\nfoxglove_msgs/Color color\n"
                             "foxglove_msgs/Color[] colors\nuint32[] indices\n",
    "TextPrimitive": "geometry_msgs/Pose pose\nbool billboard\nfloat64 font_size\nbool scale_invariant\n"
                     "foxglove_msgs/Color color\nstring text\n",
    "ModelPrimitive": "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nfoxglove_msgs/Color color\nbool override_color\n"
                      "string url\nstring media_type\nuint8[] data\n",
    "SceneEntityDeletion": "uint8 MATCHING_ID=0\nuint8 ALL=1\nbuiltin_interfaces/Time timestamp\nuint8 type\nstring id\n",
    "SceneEntity": "builtin_interfaces/Time timestamp\nstring frame_id\nstring id\nbuiltin_interfaces/Duration lifetime\n"
                   "bool frame_locked\nfoxglove_msgs/KeyValuePair[] metadata\nfoxglove_msgs/ArrowPrimitive[] arrows\n"
                   "foxglove_msgs/CubePrimitive[] cubes\nfoxglove_msgs/SpherePrimitive[] spheres\n"
                   "foxglove_msgs/CylinderPrimitive[] cylinders\nfoxglove_msgs/LinePrimitive[] lines\n"
                   "foxglove_msgs/TriangleListPrimitive[] triangles\nfoxglove_msgs/TextPrimitive[] texts\n"
                   "foxglove_msgs/ModelPrimitive[] models\n",
    "SceneUpdate": "foxglove_msgs/SceneEntityDeletion[] deletions\nfoxglove_msgs/SceneEntity[] entities\n",
}


def register(store) -> None:
    """Add the foxglove_msgs scene types to a rosbags typestore (once; later calls do nothing)."""
    if SCENE_UPDATE in store.types:
        return
    from rosbags.typesys import get_types_from_msg

    types = {}
    for name, text in DEFINITIONS.items():
        types.update(get_types_from_msg(text, f"foxglove_msgs/msg/{name}"))
    store.register(types)
