# The paper's case: the left end on the engaged NTZCB from t = 0, the right end on the PID AMB.
name: paper_ntzcb
description: Left end on the engaged NTZCB from t = 0, right end on the PID AMB (Zhu & Zheng, Fig. 4 case).
parameters:
  sim.initial_support: ntzcb
  sim.duration: 0.05
  rotor.speed_rpm: 30000.0
