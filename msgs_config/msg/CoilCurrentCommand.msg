# AMB control-current command computed from one sensor sample.
# header.stamp equals the stamp of the RotorDisplacement it answers (simulation time).
std_msgs/Header header
# seq of the RotorDisplacement this command answers.
uint64 seq
# Control currents (deviation from bias) in amperes.
# b = left AMB (catcher end), a = right AMB.
float64 i_xb
float64 i_yb
float64 i_xa
float64 i_ya
# Whether the controller drives the left / right AMB (false: channel commands are 0 and ignored).
bool left_active
bool right_active
