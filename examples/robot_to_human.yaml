kind: r2h
# Robot-to-human handover: the Panda giver picks the CSI shaft from the box, looks for the
# person's hand with its wrist camera, plans the exchange from it (the shaft's free end
# towards the hand) and releases only when it feels the pull (f_x < -3 N); a simulated
# person comes into a seeded place in front of the robot, reaches, closes on the free end
# and pulls with a seeded force profile. Every key: `fsm-handover schema --kind r2h`.
# Sweep the person's behaviour, e.g.
#   fsm-handover campaign examples/robot_to_human.yaml --trials 20 \
#     --sweep human.behaviour=steady,hesitant,weak_then_strong,sideways,takes_and_lets_go,never_takes
name: robot_to_human
seed: 0
episode_timeout_s: 60
scene:
  shaft: CSI            # CSI | CSE | random
perception:
  detector:
    name: color         # the giver's shaft detector
  hand:
    name: hand_color    # the giver's hand detector (camera only)
handover:
  release_threshold_N: -3.0
  hold_timeout_s: 15
  pull_bound_N: 25
  human_hold_s: 1.0
human:
  behaviour: steady     # steady | hesitant | weak_then_strong | sideways | takes_and_lets_go | never_takes
  region:
    xyz_min_m: [0.78, -0.22, 0.26]
    xyz_max_m: [0.92, 0.18, 0.40]
  pull_peak_N: [9.0, 13.0]
# The world is not the robot's model: joint friction, link and payload mass errors, noisy and
# biased torque sensors, encoders, a tick of latency, camera intrinsics and hand-eye errors
# (`fsm-handover schema --kind r2h` lists each `reality.*` quantity; `ideal` = none of it).
reality:
  profile: lab          # ideal | lab | harsh
