# The 2-DOF spherical gearshift of seed 001 (Gallardo, Rico et al., Dynamics of parallel
# manipulators by means of screw theory, section 5; PERCRO's haptic gear shifter): two
# chains of revolute joints whose axes all meet at the centre O.  Chain c1: j1 about x
# (actuator q1), j2 about the yoke axis (y at home), j3 about the knob; chain c2: j1
# about y (actuator q2), j2 about the yoke axis (x at home).  The knob points along +z at
# home; its tip, 150 mm from O (our choice, a car-like lever), is the tool point.
#
# Trajectory: the knob tip through a six-speed H pattern: gates at -15, 0 and +15 deg
# across (about y, q2), throws of ±20 deg (forward +y for 1st, 3rd, 5th; back for 2nd,
# 4th, 6th), neutral between; the points lie on the 150 mm sphere, and only their
# direction counts (the platform turns about O).  What to look at: the knob orientation
# error |dr| (rad) and its tip displacement |dp| (|dr| x 150 mm), along the pattern.
# Tolerances: the direction of every joint axis (wx, wy: tilts about the two axes normal
# to it, ±0.01 deg) and the two drives (±0.01 deg).  Only rotations close here, so the
# translation errors of the axes (vx, vy, vz: axes that miss O, the non-concurrency of
# seed 001) and the clearance of the pins (a translation normal to the pin) do not change
# the knob orientation.  The structural entry has no vx, vy, vz for spherical2, and a
# clearance entry on the pins (c1.j1 .. c2.j2) is accepted but gives exactly zero, so
# neither is here.  Expect |dr| p99 about 0.36 mrad and |dp| p99 about 0.05 mm; the
# drives give about 54 % of the mean square |dr|, the axis directions 46 %.
name: gearshift
units: {length: mm, angle: deg}
mechanism:
  kind: spherical2
  knob: 150                     # centre O to knob tip (mm)
tolerances:
  - name: axis-directions       # c1.j1, c1.j2, c1.j3, c2.j1, c2.j2
    source: structural
    joints: all
    params: {wx: "±0.01 deg", wy: "±0.01 deg"}
  - name: drives                # q1, q2
    source: actuation
    actuators: all
    value: {tol: "0.01 deg", distribution: uniform}
trajectory:
  kind: cartesian-path          # knob tip positions; their directions give the poses
  points:
    - [0.0, 0.0, 150.0]         # neutral
    - [-38.8, 0.0, 144.9]       # left gate
    - [-36.5, 51.3, 136.2]      # 1st
    - [-38.8, 0.0, 144.9]
    - [-36.5, -51.3, 136.2]     # 2nd
    - [-38.8, 0.0, 144.9]
    - [0.0, 0.0, 150.0]         # neutral
    - [0.0, 51.3, 141.0]        # 3rd
    - [0.0, 0.0, 150.0]
    - [0.0, -51.3, 141.0]       # 4th
    - [0.0, 0.0, 150.0]
    - [38.8, 0.0, 144.9]        # right gate
    - [36.5, 51.3, 136.2]       # 5th
    - [38.8, 0.0, 144.9]
    - [36.5, -51.3, 136.2]      # 6th
    - [38.8, 0.0, 144.9]
    - [0.0, 0.0, 150.0]         # neutral
  steps: 5                      # 81 poses
sampling: {samples: 4000, seed: 11}
model: both
checks:
  - "drot_rad.p99 < 0.001"
  - "dpos_mm.p99 < 0.1"
