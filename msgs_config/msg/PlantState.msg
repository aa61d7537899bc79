# True plant state after one control sample (simulation time in header.stamp).
std_msgs/Header header
uint64 seq

uint8 MODE_LEVITATED=0
uint8 MODE_NTZCB=1
uint8 MODE_TRANSITION=2
uint8 MODE_UNSUPPORTED=3
# Which support carries the left end.
uint8 support_mode
bool left_amb_active
bool right_amb_active
bool magnet_on

# Rotor generalised coordinates [xc m, yc m, theta_x rad, theta_y rad] and their rates.
float64[4] q
float64[4] q_dot
# True displacements at b, s and the AMB a [m].
float64 xb
float64 yb
float64 xs
float64 ys
float64 xa
float64 ya
# Moveable supporting pedestals: displacement from the free spring, positive towards the race [m], velocity [m/s].
float64 xp1
float64 xp2
float64 vp1
float64 vp2
# Edge contact forces [N] for edges 1..4, x and y components (>= 0).
float64[4] contact_force_x
float64[4] contact_force_y
# Edge penetrations [m] (negative: open).
float64[4] penetration_x
float64[4] penetration_y
# Electromagnet force per MSP [N].
float64 magnet_force
# AMB forces applied [Fxb, Fyb, Fxa, Fya] [N].
float64[4] amb_force
# Applied (saturated) coil currents [i_xb, i_yb, i_xa, i_ya] [A].
float64[4] applied_current
# Rotor speed [rev/min].
float64 speed_rpm
