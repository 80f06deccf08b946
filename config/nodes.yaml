# Parameters of the biped_control nodes run one by one (README, "Node by node"):
#   ros2 run biped_control <executable> --ros-args --params-file config/nodes.yaml \
#       -r __node:=<node name>
# Only what differs from a node's declared defaults (`ros2 run biped_control <executable>
# --help` lists them), so `-p name:=value` after the file changes one value and nothing here
# hides a default.  The values are those launch_graph gives config/graph.yaml's graph
# (biped_control.run.launch_graph.node_plan), except that the plant walks until stopped
# (duration 0) and has no recorder to wait for.  No node runs on ROS sim time (use_sim_time
# false, the default; docs/architecture.md, Timing).  The /**/ prefix matches a node in any
# namespace.
/**:
  ros__parameters:
    synergy_file: out/synergy/level/synergy.npz   # relative to the working directory
    # The servo parameters (bandwidth_hz, frontal_bandwidth_hz, zeta, tau_a, tau_max) are
    # declared by plant_simulator (the drives), load_feedforward and every joint_servo and
    # must agree: change them here, for all nodes at once.
/**/plant_simulator:
  ros__parameters:
    clock_every: 10              # /clock every 20 ms: all the program publishers need
    start_clock_subscribers: 9   # tick 0 once the 8 function generators, load_feedforward
    start_state_subscribers: 8   # and the 8 servos are matched: start nodes in any order
    command_publishers: 8        # one per servo: a further one stops the run, named
# load_feedforward (publish_offset 0), transducer_feedback, compensator: their defaults
# stability_monitor (optional, an observer: the plant does not wait for it): its defaults
/**/fg_l_ankle_pitch:
  ros__parameters:
    joint: l_ankle_pitch
/**/fg_l_knee:
  ros__parameters:
    joint: l_knee
    publish_offset: 0.02    # s: the windows staggered over the 0.1 s slot
/**/fg_l_hip_pitch:
  ros__parameters:
    joint: l_hip_pitch
    publish_offset: 0.02    # s: the windows staggered over the 0.1 s slot
/**/fg_r_ankle_pitch:
  ros__parameters:
    joint: r_ankle_pitch
    publish_offset: 0.04    # s: the windows staggered over the 0.1 s slot
/**/fg_r_knee:
  ros__parameters:
    joint: r_knee
    publish_offset: 0.04    # s: the windows staggered over the 0.1 s slot
/**/fg_r_hip_pitch:
  ros__parameters:
    joint: r_hip_pitch
    publish_offset: 0.06    # s: the windows staggered over the 0.1 s slot
/**/fg_trunk_pitch:
  ros__parameters:
    joint: trunk_pitch
    publish_offset: 0.06    # s: the windows staggered over the 0.1 s slot
/**/fg_frontal:
  ros__parameters:
    joint: frontal
    publish_offset: 0.08    # s: the windows staggered over the 0.1 s slot
# One servo per drive, as drawn in Fig. 18 (launch_graph's servo_bank: false).  A bank of all
# eight instead (graph.yaml's default): one joint_servo with
#   -p joints:=l_ankle_pitch,l_knee,l_hip_pitch,r_ankle_pitch,r_knee,r_hip_pitch,trunk_pitch,frontal
# and the plant's command_publishers and start_state_subscribers 1 instead of 8.
/**/servo_l_ankle_pitch:
  ros__parameters:
    joint: l_ankle_pitch
/**/servo_l_knee:
  ros__parameters:
    joint: l_knee
/**/servo_l_hip_pitch:
  ros__parameters:
    joint: l_hip_pitch
/**/servo_r_ankle_pitch:
  ros__parameters:
    joint: r_ankle_pitch
/**/servo_r_knee:
  ros__parameters:
    joint: r_knee
/**/servo_r_hip_pitch:
  ros__parameters:
    joint: r_hip_pitch
/**/servo_trunk_pitch:
  ros__parameters:
    joint: trunk_pitch
/**/servo_frontal:
  ros__parameters:
    joint: frontal
# synergy_replanner (optional: graph.replanner): give every gait follower the library too,
# -p synergy_library:=out/synergy/library/index.json (README, "Node by node").
/**/synergy_replanner:
  ros__parameters:
    library: out/synergy/library/index.json   # synthesize_gait --library
