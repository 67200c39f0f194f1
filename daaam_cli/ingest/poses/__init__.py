"""Pose estimation for recordings without camera poses (``ingest.poses: auto | given | estimate``)."""
