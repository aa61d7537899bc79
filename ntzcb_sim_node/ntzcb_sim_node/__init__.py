"""ntzcb_sim_node: nonlinear plant of the AMB rotor with the NTZCB catcher bearing (pure core + ROS node)."""
