# Eddy-current sensor readings of one control sample.
# header.stamp is the SIMULATION time of the sample (t_k = k / rate_hz).
std_msgs/Header header
# Sample index k (starts at 0, +1 per control period); gaps reveal lost messages.
uint64 seq
# Displacements in metres: catcher-bearing end (b) and right sensor (s).
float64 xb
float64 yb
float64 xs
float64 ys
# Per-channel validity [xb, yb, xs, ys]: false while a sensor fault (dropout) holds the value.
bool[4] valid
