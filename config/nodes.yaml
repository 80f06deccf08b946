# Parameters of the biped_control nodes, for
#   ros2 run biped_control <node> --ros-args --params-file config/nodes.yaml -r __node:=<name>
# (launch_graph sets the same values itself from config/graph.yaml).  Each node documents
# its parameters: ros2 run biped_control <node> --help.
/**:
  ros__parameters:
    synergy_file: out/synergy/level_flat/synergy.npz   # written by `bash .ci/main`
    use_sim_time: true
plant_simulator:
  ros__parameters:
    use_sim_time: false
    mode: lockstep          # lockstep | realtime
    control_period: 0.002
    duration: 0.0           # 0: forever
    push_duration: 0.1
    clock_every: 10          # /clock every 10 ticks (20 ms): the program publishers need no more
load_feedforward:
  ros__parameters:
    window: 0.2
    publish_period: 0.1
    bandwidth_hz: 5.0
    frontal_bandwidth_hz: 1.0
transducer_feedback:
  ros__parameters:
    use_sim_time: false
    threshold: 10.0
compensator:
  ros__parameters:
    use_sim_time: false
    mode: auto              # gyro | transducer | auto
    enabled: true
fg_l_ankle_pitch:
  ros__parameters:
    joint: l_ankle_pitch
    window: 0.2
    publish_period: 0.1
fg_l_knee:
  ros__parameters:
    joint: l_knee
    window: 0.2
    publish_period: 0.1
fg_l_hip_pitch:
  ros__parameters:
    joint: l_hip_pitch
    window: 0.2
    publish_period: 0.1
fg_r_ankle_pitch:
  ros__parameters:
    joint: r_ankle_pitch
    window: 0.2
    publish_period: 0.1
fg_r_knee:
  ros__parameters:
    joint: r_knee
    window: 0.2
    publish_period: 0.1
fg_r_hip_pitch:
  ros__parameters:
    joint: r_hip_pitch
    window: 0.2
    publish_period: 0.1
fg_trunk_pitch:
  ros__parameters:
    joint: trunk_pitch
    window: 0.2
    publish_period: 0.1
fg_frontal:
  ros__parameters:
    joint: frontal
    window: 0.2
    publish_period: 0.1
servo_l_ankle_pitch:
  ros__parameters:
    use_sim_time: false
    joint: l_ankle_pitch
    control_period: 0.002
    bandwidth_hz: 5.0
    frontal_bandwidth_hz: 1.0
    use_feedforward: true
    use_compensation: true
servo_l_knee:
  ros__parameters:
    use_sim_time: false
    joint: l_knee
    control_period: 0.002
    bandwidth_hz: 5.0
    frontal_bandwidth_hz: 1.0
    use_feedforward: true
    use_compensation: true
servo_l_hip_pitch:
  ros__parameters:
    use_sim_time: false
    joint: l_hip_pitch
    control_period: 0.002
    bandwidth_hz: 5.0
    frontal_bandwidth_hz: 1.0
    use_feedforward: true
    use_compensation: true
servo_r_ankle_pitch:
  ros__parameters:
    use_sim_time: false
    joint: r_ankle_pitch
    control_period: 0.002
    bandwidth_hz: 5.0
    frontal_bandwidth_hz: 1.0
    use_feedforward: true
    use_compensation: true
servo_r_knee:
  ros__parameters:
    use_sim_time: false
    joint: r_knee
    control_period: 0.002
    bandwidth_hz: 5.0
    frontal_bandwidth_hz: 1.0
    use_feedforward: true
    use_compensation: true
servo_r_hip_pitch:
  ros__parameters:
    use_sim_time: false
    joint: r_hip_pitch
    control_period: 0.002
    bandwidth_hz: 5.0
    frontal_bandwidth_hz: 1.0
    use_feedforward: true
    use_compensation: true
servo_trunk_pitch:
  ros__parameters:
    use_sim_time: false
    joint: trunk_pitch
    control_period: 0.002
    bandwidth_hz: 5.0
    frontal_bandwidth_hz: 1.0
    use_feedforward: true
    use_compensation: true
servo_frontal:
  ros__parameters:
    use_sim_time: false
    joint: frontal
    control_period: 0.002
    bandwidth_hz: 5.0
    frontal_bandwidth_hz: 1.0
    use_feedforward: true
    use_compensation: true
