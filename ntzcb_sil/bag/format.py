"""Constants of the ntzcb-sil bag format (documented in docs/bags.md); no ROS imports, cheap to import."""

from __future__ import annotations

TOPIC_SENSORS = "/sensors/displacement"
TOPIC_COMMAND = "/amb/command"
TOPIC_STATE = "/plant/state"
TOPIC_EVENTS = "/events"
TOPIC_CLOCK = "/clock"
TOPIC_CONTACTS = "/plant/contacts"  # ContactState at every sample of the event windows (docs/catch.md §1)
# Written by the recorder itself (not subscribed): the run configuration as JSON, log time 0.
TOPIC_CONFIG = "/run/config"
CONFIG_TYPE = "std_msgs/msg/String"
# custom_data values that hold JSON (decoded in /run/config and by bagread.run_config).
JSON_KEYS = ("parameters", "failures", "record_stats", "timeline", "replay", "run_problems", "run_summary")
# Topics whose publishers are latched (transient local) when replayed.
LATCHED_TOPICS = (TOPIC_EVENTS, TOPIC_CONFIG)
CHUNK_BYTES = 64 * 1024  # the recorder closes the MCAP chunk (and flushes it to the OS) after this many bytes
FLUSH_PERIOD = 0.25  # ... and at least this often [wall s]
