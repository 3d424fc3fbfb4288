# Gough–Stewart platform, the second example of seed 001 (Gallardo, Rico et al., Dynamics
# of parallel manipulators by means of screw theory, section 6): six legs, each a U joint
# on the base, an actuated prismatic leg and a ball (S) on the platform.  The paper gives
# no dimensions; ours are a typical bench-size hexapod: base anchors on a 300 mm circle,
# platform anchors on a 150 mm circle, both in pairs 20 deg apart (pairs at 0/120/240 deg
# on the base, 60/180/300 deg on the platform, crossed), platform 400 mm above the base at
# home (there every leg is 451.2 mm long; these are the legs' home readings).
#
# The platform centre (the tool point) goes once around a 50 mm circle at z = 400 mm
# while it tilts by ±5 deg in roll and pitch and turns ±5 deg in yaw (`screwerr validate`
# lists the leg commands, 426..478 mm).  What to look at: every source here acts through
# the six leg lengths only (an anchor error by its component along the leg, a base pin's
# play by its share along the leg), and each source is alike on all six legs, so |dp| and
# |dr| get the same source shares: the base U pins (10 H7/g6, 5..29 um clearance) about
# 30 %, each group of anchors and the leg offsets about 18 %, the platform balls (10 um)
# 13 %, the leg actuators (±5 um) 3 %.
# Expect |dp| p99 about 0.07 mm, |dr| p99 about 0.3 mrad; the first-order worst case
# over the tolerance region is about 0.39 mm.
name: gough-stewart
units: {length: mm, angle: deg}
mechanism:
  kind: gough-stewart
  base_radius: 300
  platform_radius: 150
  base_spacing: 20              # angle between the two anchors of a pair
  platform_spacing: 20
  home: {xyz: [0, 0, 400], rpy: [0, 0, 0]}
tolerances:
  - name: base-anchors          # base anchor position of each leg, base frame
    source: structural
    legs: all
    params: {bx: "±0.02 mm", by: "±0.02 mm", bz: "±0.02 mm"}
  - name: platform-anchors      # platform anchor position, platform frame
    source: structural
    legs: all
    params: {px: "±0.02 mm", py: "±0.02 mm", pz: "±0.02 mm"}
  - name: leg-offset            # leg length at the home reading (calibration offset)
    source: structural
    legs: all
    params: {L0: "±0.02 mm"}
  - name: leg-actuators         # encoder / ball-screw error of each leg
    source: actuation
    legs: all
    value: {tol: "5 um", distribution: uniform}
  - name: base-u-pins           # both pins of every base U joint: l1.base.1, l1.base.2, ...
    source: clearance
    joints: all
    fit: "10 H7/g6"
  - name: platform-balls        # l1.platform .. l6.platform, in contact
    source: ball-clearance
    balls: all
    value: "10 um"
trajectory:
  kind: cartesian-path          # platform poses: centre position and roll, pitch, yaw
  points:
    - [50, 0, 400]
    - [0, 50, 400]
    - [-50, 0, 400]
    - [0, -50, 400]
    - [50, 0, 400]
  orientations:
    - [0, 0, 0]
    - [5, 0, 5]
    - [0, 5, 0]
    - [-5, 0, -5]
    - [0, -5, 0]
  segments:                     # quarter arcs about the circle's centre
    - {circle: {centre: [0, 0, 400]}}
    - {circle: {centre: [0, 0, 400]}}
    - {circle: {centre: [0, 0, 400]}}
    - {circle: {centre: [0, 0, 400]}}
  steps: 10                     # 41 poses
sampling: {samples: 4000, seed: 1}
model: both
checks:
  - "dpos_mm.p99 < 0.1"
  - "drot_rad.p99 < 0.0005"
