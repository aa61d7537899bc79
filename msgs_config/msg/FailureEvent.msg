# A fault or plant event. header.stamp: simulation time at which the event is published.
std_msgs/Header header
# Unique id per run (injector events count from 1; plant-side events from 1000000).
uint64 id
# Kind, e.g. left_amb_failure, amb_power_loss, amplifier_saturation, amplifier_dead,
# sensor_stuck, sensor_noise, sensor_dropout, controller_stall, clear, armed,
# and plant reactions such as command_timeout, bad_command, divergence, touchdown.
string kind
# Target: left | right | both | a channel name (xb, yb, xa, ya) | "" when not applicable.
string target
# Simulation time at which the event takes effect [s].
float64 t_apply
# Duration of the fault [s]; 0 = permanent.
float64 duration
# Kind-specific value (e.g. current limit in A, noise std in m).
float64 value
# Who raised it: schedule | service | plant | controller | injector.
string source
# Human-readable detail.
string detail
