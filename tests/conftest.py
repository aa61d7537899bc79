"""Test-session defaults: every test process gets its own ROS domain and localhost-only discovery."""

from __future__ import annotations

import os

# A distinct ROS_DOMAIN_ID per test process (0..101 are valid with the default port mapping);
# child processes started by the tests inherit it.
os.environ["ROS_DOMAIN_ID"] = str(1 + os.getpid() % 100)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
