# biped_control: the one description of the mechanism of Fig. 3 (Vukobratovic & Stepanenko 1972).
# The MuJoCo model (biped_control/plant/model.py) and every analytic computation are built from this file.
#
# Segment parameters: de Leva P (1996) Adjustments to Zatsiorsky-Seluyanov segment inertia
#   parameters, J Biomech 29(9):1223-1230, Table 4, male column (copied from
#   ../shared/data/anthropometry/deleva1996_table4_bsp.csv, itself from BMClab/BMC
#   data/BSP_ZdeLeva.txt @ 2367332f).  mass_pct: % of body mass; cm_pct: centre of mass in % of
#   segment length from the ORIGIN endpoint; r_pct: radii of gyration in % of segment length
#   (sagittal = about the medio-lateral y axis, transverse = about the antero-posterior x axis,
#   longitudinal = about the segment's long axis).  Lengths are de Leva's mean male lengths scaled
#   from 1.741 m to body.height (factor height/1.741), except where a comment says otherwise.
#   Changed here: Hand is merged into the forearm segment (mass added, CM and radii recomputed in
#   code by the parallel-axis theorem); the trunk is split as de Leva does (LowerTrunk = pelvis;
#   MiddleTrunk + UpperTrunk + Head + arms = the upper body that turns with psi).
# Joint heights and widths: Winter DA (2009) Fig. 4.1 after Drillis & Contini (1966), as fractions
#   of body height (../shared/data/anthropometry/drillis_contini_via_winter_fig4_1_lengths.csv).
#
# Frame: x forward (walking direction), y to the left, z up.  Angles in degrees in this file,
# radians everywhere in code.
body:
  mass: 70.0            # kg
  height: 1.75          # m
  reference_height: 1.741   # de Leva reference subject height, m (length scaling)

segments:
  foot:        {mass_pct: 1.37,  length_mm: 258.1, cm_pct: 44.15, r_pct: [25.7, 24.5, 12.4]}   # HEEL -> TTIP
  shank:       {mass_pct: 4.33,  length_mm: 434.0, cm_pct: 44.59, r_pct: [25.5, 24.9, 10.3]}   # KJC -> LMAL
  thigh:       {mass_pct: 14.16, length_mm: 422.2, cm_pct: 40.95, r_pct: [32.9, 32.9, 14.9]}   # HJC -> KJC
  pelvis:      {mass_pct: 11.17, length_mm: 145.7, cm_pct: 61.15, r_pct: [61.5, 55.1, 58.7]}   # LowerTrunk OMPH -> MIDH
  middle_trunk: {mass_pct: 16.33, length_mm: 215.5, cm_pct: 45.02, r_pct: [48.2, 38.3, 46.8]}  # XYPH -> OMPH
  upper_trunk: {mass_pct: 15.96, length_mm: 170.7, cm_pct: 29.99, r_pct: [71.6, 45.4, 65.9]}   # SUPR -> XYPH
  head:        {mass_pct: 6.94,  length_mm: 203.3, cm_pct: 59.76, r_pct: [36.2, 37.6, 31.2]}   # VERT -> MIDG
  upper_arm:   {mass_pct: 2.71,  length_mm: 281.7, cm_pct: 57.72, r_pct: [28.5, 26.9, 15.8]}   # SJC -> EJC
  forearm:     {mass_pct: 1.62,  length_mm: 268.9, cm_pct: 45.74, r_pct: [27.6, 26.5, 12.1]}   # EJC -> WJC
  hand:        {mass_pct: 0.61,  length_mm: 86.2,  cm_pct: 79.0,  r_pct: [62.8, 51.3, 40.1]}   # WJC -> MET3

geometry:
  ankle_height_frac: 0.039    # ankle joint above the sole, fraction of height (Drillis & Contini)
  foot_width_frac: 0.055      # fraction of height
  heel_behind_ankle: 0.25     # heel lies this fraction of foot length behind the ankle joint
  hip_width: 0.16             # m, distance between the hip joint centres (= step width, Fig. 6 d1)
  neck_length: 0.03           # m, SUPR -> MIDG gap carried by the head
  shoulder_width: 0.36        # m, distance between the shoulder joint centres
  shoulder_below_supr: 0.03   # m, shoulder joint centres below the suprasternale
  elbow_flexion_deg: 15.0     # the arms hang carried with the trunk, elbows slightly flexed

# Fig. 9: three vertical force transducers under each foot.  A under the heel, B and C under the
# forefoot (B on the left side of the foot, C on the right).  Positions are relative to the
# nominal point N of the resultant force (the foot "centre" of Fig. 5); N lies n_ahead_of_ankle
# in front of the ankle joint.  Eq. 35: s (F_Bz - F_Cz) = M_x,  d1 F_Az - d2 (F_Bz + F_Cz) = M_y.
# The pads are the foot's only contacts, in the MuJoCo model and in the synthesis alike, so the
# foot's whole load passes through them: the foot rolls on A after heel strike (phase a of
# Fig. 5, the moment point +l1 = d1 behind N), stands on A, B, C (phase b), and rolls on the
# line B-C at push-off (phase c, -l2 = d2 ahead of N); each pad rolls without slipping.
transducers:
  n_ahead_of_ankle: 0.045   # m
  d1: 0.095                 # m, A lies d1 behind N
  d2: 0.12                  # m, B and C lie d2 in front of N
  s: 0.04                   # m, B at +s, C at -s (lateral)
  radius: 0.008             # m, contact sphere radius of a transducer pad

joints:       # ranges used for plausibility checks and the MuJoCo joint limits (degrees)
  hip_pitch:   {range: [-35.0, 70.0]}    # flexion positive (thigh forward)
  knee:        {range: [0.0, 120.0]}     # flexion positive (shank backward)
  ankle_pitch: {range: [-45.0, 60.0]}    # dorsiflexion positive (toes up); more than a human ankle (~30 deg): see docs/gait.md
  trunk_pitch: {range: [-25.0, 25.0]}    # psi: forward lean positive
  frontal:     {range: [-25.0, 25.0]}    # theta: legs tilted, pelvis displaced to +y positive

contact:
  friction: 1.0
  torsional_friction: 0.02  # m: the largest moment about the normal is this times the normal
                            # force: a pad's rubber disc of 3 cm radius (2/3 r mu; the sphere of
                            # `radius` is only its collision shape). It keeps a foot standing on
                            # one pad from spinning: with 0.005 (an 8 mm patch) the heel pad let
                            # the foot turn 1.5 deg per step (docs/bench/contact.md)
  cone: elliptic            # MuJoCo's friction cone (elliptic or pyramidal), with
  impratio: 10.0            # the friction constraints 10 times harder than the normal one.
                            # MuJoCo's constraints are soft: with the pyramidal cone and
                            # impratio 1 a loaded pad crept along the ground at 4 mm/s (median),
                            # which no rubber pad does, and the centre of pressure missed the ZMP
                            # law by 1.2 cm (median; p95 3.8 cm). An impratio above 1 has "the
                            # general effect of preventing slip" (MuJoCo's XML reference, option):
                            # elliptic with 10, 0.5 mm/s and 0.3 / 1.0 cm (docs/benchmarks.md,
                            # "The pads crept"; bench/bench_contact.py --cones)
  solref: [0.005, 1.0]
  solimp: [0.95, 0.99, 0.001]

simulation:
  timestep: 0.001      # s
  gravity: 9.81        # m/s^2

# Physical limits of the plant's inputs (docs/architecture.md, "Input limits"): a command or a
# push beyond them is rejected and counted by plant_simulator, never applied.
limits:
  max_torque: 2000.0        # N m, one drive's command, a valve demand (the servos saturate
                            # theirs here; the drives' torques at 150-404 N m)
  max_push_force: 5000.0    # N, magnitude of a push (about 7 body weights)
