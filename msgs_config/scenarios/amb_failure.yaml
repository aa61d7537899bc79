# Levitated on both AMBs, then the left AMB fails at failure.time and the NTZCB catches the left end.
name: amb_failure
description: Levitated, left-AMB failure at failure.time, the NTZCB engages and carries the left end.
parameters:
  sim.initial_support: levitated
  sim.duration: 0.3
  rotor.speed_rpm: 30000.0
  failure.time: 0.05
  failure.kind: left_amb_failure
  failure.target: left
