# Human-to-robot handover (UR3 + Allegro hand, a simulated human presenting an object).
# Defaults are the original protocol: spawn region 17/12 pi <= phi <= 19/12 pi,
# 0 <= theta <= pi/6, object rolled by tilt_deg. Every key: `fsm-handover schema --kind h2r`.
# Sweep any scalar key, e.g.
#   fsm-handover campaign examples/human_to_robot.yaml --sweep tilt_deg=0,30,60,90,random --trials 100
kind: h2r
name: human_to_robot
seed: 0
episode_timeout_s: 20
object: bottle          # bottle | banana | random
tilt_deg: 30            # roll of the object [deg], 0..90 (tilt_mode: random draws 0..90)
tilt_mode: fixed
spawn:
  phi_deg: [255, 285]
  theta_deg: [0, 30]
  rho_m: [0.30, 0.40]
human:
  approach_s: 1.0
  tremor_amplitude_m: 0.0015
  release_fraction: 0.35
robots:
  receiver:
    camera:
      xyz_base_m: [0.45, 0.05, 0.40]
      target_base_m: [0.0, -0.36, 0.08]
      rate_hz: 10
perception:
  detector:
    name: h2r_color     # h2r_color (camera only: boxes and class from the image) | oracle
controllers:
  reach: qp             # qp | policy (policy_path: .npz or SB3 .zip; empty: the shipped PPO)
  margin_m: 0.03
  # the UR3 reads joint torque from motor currents: take its stated friction of the commanded
  # motion off them (false under reality.profile=ideal, which has no friction to take off)
  friction_compensation: true
# The world is not the robots' model: joint friction, link and payload mass errors, noisy and
# biased torque sensors, encoders, a tick of latency, camera intrinsics and hand-eye errors
# (`fsm-handover schema --kind h2r` lists each `reality.*` quantity; `ideal` = none of it).
reality:
  profile: lab          # ideal | lab | harsh
