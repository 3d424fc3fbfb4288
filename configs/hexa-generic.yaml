# A 6-RSS "Hexa" robot (Pierrot's HEXA family: a six-arm Delta) with no front-end of its
# own, written limb by limb with `kind: parallel` (docs/config.md, "Parallel mechanisms").
# The geometry is ours: six actuated arms on R joints at a 200 mm base radius, in pairs
# at -15/+15, 105/135 and 225/255 deg, each axis along the base circle's tangent (turned
# so that a positive angle raises the arm, as in a Delta); 150 mm arms, radial and level
# at home (joint values 0), each ending in a ball (S elbow); a rod of about 400 mm
# (401.8, implied by the points) to a ball (S) on the platform, at an 80 mm radius in
# pairs 20 deg apart at 60/180/300 deg, crossed like a Gough–Stewart platform (the arm at
# +15 deg reaches the anchor at 50 deg, the one at -15 deg the anchor at -50 deg), so
# that the home pose is far from singular.  Platform at home 280 mm above the base.
#
# Every limb reads actuated R - S - S, so each closes as one distance (the rod length)
# and the six distances fix the platform's six coordinates; `spin:` turns each ball's
# three-angle form about its rod, far from its singular direction.  Trajectory: small
# 6-DOF moves about home (±15 mm across, ±10 mm in z, ±5 deg about each axis; the arms
# stay within -10..11 deg, see `screwerr validate`).  What to look at: the contribution
# table.  As in a Gough–Stewart platform every source acts through the six rod
# distances, so |dp| and |dr| share alike: the arm drives (±0.01 deg, ±26 um at the
# elbow) about 29 %, the ball play (12 um at each of the 12 balls) 25 %, the ball-centre
# positions 23 %, the arm-axis errors 13 %, the arm bearings (10 H7/g6) 10 %.  Expect
# |dp| p99 about 0.07 mm and |dr| p99 about 0.9 mrad.
name: hexa-generic
units: {length: mm, angle: deg}
mechanism:
  kind: parallel
  home: {xyz: [0, 0, 280], rpy: [0, 0, 0]}    # the platform pose at home
  limbs:                                      # base to platform, points at home (base frame)
    - name: l1
      joints:
        - {name: arm, type: R, point: [193.185, -51.764, 0], axis: [-0.259, -0.966, 0], actuator: q1, home: 0}
        - {name: elbow, type: S, point: [338.074, -90.587, 0], spin: [-0.713, 0.073, 0.697]}
        - {name: platform, type: S, point: [51.423, -61.284, 280], spin: [-0.713, 0.073, 0.697]}
    - name: l2
      joints:
        - {name: arm, type: R, point: [193.185, 51.764, 0], axis: [0.259, -0.966, 0], actuator: q2, home: 0}
        - {name: elbow, type: S, point: [338.074, 90.587, 0], spin: [-0.713, -0.073, 0.697]}
        - {name: platform, type: S, point: [51.423, 61.284, 280], spin: [-0.713, -0.073, 0.697]}
    - name: l3
      joints:
        - {name: arm, type: R, point: [-51.764, 193.185, 0], axis: [0.966, 0.259, 0], actuator: q3, home: 0}
        - {name: elbow, type: S, point: [-90.587, 338.074, 0], spin: [0.294, -0.654, 0.697]}
        - {name: platform, type: S, point: [27.362, 75.175, 280], spin: [0.294, -0.654, 0.697]}
    - name: l4
      joints:
        - {name: arm, type: R, point: [-141.421, 141.421, 0], axis: [0.707, 0.707, 0], actuator: q4, home: 0}
        - {name: elbow, type: S, point: [-247.487, 247.487, 0], spin: [0.42, -0.581, 0.697]}
        - {name: platform, type: S, point: [-78.785, 13.892, 280], spin: [0.42, -0.581, 0.697]}
    - name: l5
      joints:
        - {name: arm, type: R, point: [-141.421, -141.421, 0], axis: [-0.707, 0.707, 0], actuator: q5, home: 0}
        - {name: elbow, type: S, point: [-247.487, -247.487, 0], spin: [0.42, 0.581, 0.697]}
        - {name: platform, type: S, point: [-78.785, -13.892, 280], spin: [0.42, 0.581, 0.697]}
    - name: l6
      joints:
        - {name: arm, type: R, point: [-51.764, -193.185, 0], axis: [-0.966, 0.259, 0], actuator: q6, home: 0}
        - {name: elbow, type: S, point: [-90.587, -338.074, 0], spin: [0.294, 0.654, 0.697]}
        - {name: platform, type: S, point: [27.362, -75.175, 280], spin: [0.294, 0.654, 0.697]}
tolerances:
  - name: arm-axes              # pivot position normal to the axis, axis direction
    source: structural
    joints: [l1.arm, l2.arm, l3.arm, l4.arm, l5.arm, l6.arm]
    params: {vx: "±0.02 mm", vy: "±0.02 mm", wx: "±0.02 deg", wy: "±0.02 deg"}
  - name: ball-centres          # position of every ball centre (arm and rod lengths)
    source: structural
    joints: [l1.elbow, l2.elbow, l3.elbow, l4.elbow, l5.elbow, l6.elbow,
             l1.platform, l2.platform, l3.platform, l4.platform, l5.platform, l6.platform]
    params: {vx: "±0.02 mm", vy: "±0.02 mm", vz: "±0.02 mm"}
  - name: arm-drives            # q1 .. q6
    source: actuation
    actuators: all
    value: {tol: "0.01 deg", distribution: uniform}
  - name: arm-bearings          # l1.arm .. l6.arm
    source: clearance
    joints: all
    fit: "10 H7/g6"
  - name: balls                 # l1.elbow, l1.platform, ..., in contact
    source: ball-clearance
    balls: all
    value: "12 um"
trajectory:
  kind: cartesian-path
  points:
    - [0, 0, 280]
    - [15, 0, 280]
    - [0, 15, 290]
    - [-15, 0, 270]
    - [0, -15, 280]
    - [0, 0, 280]
  orientations:
    - [0, 0, 0]
    - [5, 0, 0]
    - [0, 5, 0]
    - [0, 0, 5]
    - [-5, -5, -5]
    - [0, 0, 0]
  steps: 6                      # 31 poses
sampling: {samples: 3000, seed: 6}
model: both
checks:
  - "dpos_mm.p99 < 0.15"
  - "drot_rad.p99 < 0.002"
