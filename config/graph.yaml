# biped_control: the node graph of Fig. 18 as started by launch_graph (biped_control/run/launch_graph.py).
graph:
  synergy_file: out/synergy/level/synergy.npz   # written by `bash .ci/main` (synthesize_gait)
  mode: composed            # composed: all nodes in one process; processes: one per node
  intra_process: true       # composed: the per-tick topics between the nodes of the process
                            # skip DDS (as rclcpp's intra-process comms; outside subscribers
                            # still get them over DDS): biped_control/nodes/intra_process.py
  timing: lockstep          # lockstep: the plant steps when all 8 servo commands arrived; realtime
  control_period: 0.002     # s, one control tick (an integer number of physics steps)
  servo_bank: true          # true: one joint_servo node positions the 8 drives (one message in
                            # and out per tick: what real time needs, docs/bench/realtime.md);
                            # false: one node per drive, as drawn in Fig. 18 (the same results
                            # in lock-step)
  background_nice: 10       # processes mode: the function generators and the load feedforward
                            # (their windows reach ahead) run at this niceness, the launcher
                            # (scenario, recorder) at half of it, so the control chain gets the
                            # cores first on a loaded machine (0: all equal; docs/bench/realtime.md)
  sensor_delay: 0.0         # s (whole physics steps): the servos and the feedback blocks see
                            # the sensors this much late; the drives' tachometer loops act
                            # on the rate of the instant (it walks with 0.005: docs/benchmarks.md,
                            # "The delay margin")
  command_hold: first_order # realtime: a tick stepped before its command arrived holds the
                            # newest demand with the rate the servo sent (zero_order: at its
                            # value; docs/bench/realtime.md)
  pipeline: false           # true (needs sensor_delay >= control_period): the plant publishes
                            # tick k+1's readings as soon as it reached tick k, so the graph
                            # computes while the plant steps; lock-step runs are those without
                            # it; in realtime a command has two periods to arrive, not one
                            # (docs/bench/realtime.md)
  load_estimate: 0.0        # s: the time constant of the load estimate that scales K_j's loads
                            # by the transducers' total over the planned ground force (0: off;
                            # 0.3 carries plant_mass_scale 0.9-1.1: docs/benchmarks.md)
  plant_mass_scale: 1.0     # every mass and inertia of the simulated biped times this (a model
                            # error: the synergy and K_j keep the model's)
  clock_period: 0.02        # s between /clock messages (at most one per tick): only the program
                            # publishers run on sim time, and they need it at their publish period
  duration: 10.0            # s of sim time to walk
  feedforward: true         # superimpose K_j(t) on phi_j(t) (the load feedforward of Fig. 18)
  compensation: transducer  # none | gyro | transducer | auto (the compensating-moment block;
                            # the gyro path turns the walker: docs/bench/closed_loop.md)
  stability_monitor: false  # true: add the stability_monitor node (the margin of eqs. 68-74
                            # on stability_margin, an observer; README, docs/architecture.md)
  bandwidth_hz: 6.0         # leg and trunk servos (kp = J (2 pi f)^2, J geometric mean of A[j,j])
  frontal_bandwidth_hz: 1.0 # frontal (theta) servo
  out: runs                 # run folders are made below this
  bag: true                 # record a rosbag2 (MCAP) of the topics into the run folder
  steps: 0                  # walk this many steps (overrides duration) when > 0
  push: null                # a perturbation, e.g. {t: 3.0, body: trunk, force: [60.0, 0.0, 0.0]}
                            # (lasts the plant's push_duration, 0.1 s)
  synergy_library: []       # synergy files of other (S, T) that gait_change may select
  gait_change: null         # change S and T while walking, e.g. {t: 3.0, S: 0.9, T: 1.0}: every
                            # generator switches at the next step boundary after t
  replanner: null           # the synergy_replanner (eqs. 40-67): a new ideal synergy for a large
                            # deviation and the return to this (S, T) by eq. 45, e.g.
                            # {library: out/synergy/library/index.json, threshold: 0.015}
                            # (synthesize_gait --library writes it; threshold: RMS rad of the
                            # external angles' deviation; also margin_threshold, window,
                            # min_samples, return_steps, hold_steps, lead, c0, c1, angles:
                            # the node's parameters); every gait follower then holds the
                            # library's synergies. Measured: it saves backward pushes of
                            # 55-70 N at 1.6 s that the compensation alone does not
                            # (docs/bench/replanner.md)
