# Both ends levitated by the PID-controlled radial AMBs; the NTZCB stays disengaged.
name: levitated
description: Rotor levitated on both radial AMBs (NTZCB disengaged), 10,000 rpm.
parameters:
  sim.initial_support: levitated
  sim.duration: 0.2
  rotor.speed_rpm: 10000.0
