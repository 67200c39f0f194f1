"""Topic and frame names of the simulator's recordings (one place for the writer, the world and docs)."""

TOPIC_COLOR = "/camera/color/image_raw"
TOPIC_DEPTH = "/camera/depth/image_rect_raw"
TOPIC_INFO = "/camera/color/camera_info"
TOPIC_INSTANCE = "/camera/instance/image_raw"
TOPIC_TF = "/tf"
TOPIC_TF_STATIC = "/tf_static"

WORLD_FRAME = "world"
BASE_FRAME = "base_link"
CAMERA_LINK_FRAME = "camera_link"
OPTICAL_FRAME = "camera_color_optical_frame"
