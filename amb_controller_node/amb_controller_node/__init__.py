"""AMB controller node: discrete PID control of the two radial AMBs (pure core in :mod:`.pid`, no ROS)."""
