# The record tap (/plant/tap): a batch of serialized loop messages exactly as the plant published them
# (/sensors/displacement, /plant/state, /clock) or received them (/amb/command), in the order it did so,
# for a recorder. One batch replaces a few hundred per-sample deliveries to one more DDS reader.
# header.stamp is the SIMULATION time of the newest sample in the batch.
std_msgs/Header header
# Batch number (starts at 0, +1 per batch); gaps reveal lost batches.
uint64 seq
# Topic names; message i was sent on topics[topic_index[i]].
string[] topics
uint8[] topic_index
# Byte length of each serialized message (CDR with its 4-byte encapsulation header) ...
uint32[] sizes
# ... and the messages, concatenated.
uint8[] data
