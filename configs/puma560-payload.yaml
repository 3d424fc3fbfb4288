# The Puma 560 of configs/puma560.yaml carrying a 5 kg payload: the geometric error budget
# (D–H errors, pin play, encoders) beside the elastic one (the joints' drive stiffness and
# the two long links as aluminium tubes, bending under the payload's weight).
#
# Joint stiffness (joint + gearbox + drive, about the joint axis): 80 kN m/rad at the
# shoulder, 50 at the elbow, 15 and 10 at the wrist — typical of a 5 kg-class arm (our
# choice; Corke's Puma model gives no stiffness).  Links: the upper arm (the link j2
# moves, 432 mm) and the forearm (j3, j4) as 80 x 5 mm aluminium tubes.  The payload:
# 5 kg, centre of gravity 60 mm out along the tool axis, static (inertial loads off).
# What to look at: the elastic rows of the summary (dz_el_mm: the sag under the
# weight) against the geometric spread, and el_work in contributions.parquet (which
# stiffness to raise).
name: puma560-payload
units: {length: mm, angle: deg}
mechanism:
  kind: serial
  convention: dh
  joints:
    - {name: j1, type: R, theta: 0, d: 0,      a: 0,     alpha: 90}
    - {name: j2, type: R, theta: 0, d: 0,      a: 431.8, alpha: 0}
    - {name: j3, type: R, theta: 0, d: 150.05, a: 20.32, alpha: -90}
    - {name: j4, type: R, theta: 0, d: 431.8,  a: 0,     alpha: 90}
    - {name: j5, type: R, theta: 0, d: 0,      a: 0,     alpha: -90}
    - {name: j6, type: R, theta: 0, d: 0,      a: 0,     alpha: 0}
  tool: {xyz: [0, 0, 56.25], rpy: [0, 0, 0]}
tolerances:
  - {source: dh, joints: all, params: {a: "±0.05 mm", d: "±0.05 mm", alpha: "±0.01 deg", theta: "±0.01 deg"}}
  - {source: clearance, joints: [j2, j3], fit: "40 H7/g6"}
  - {source: actuation, joints: all, value: "±0.01 deg", distribution: uniform}
loads:
  gravity: [0, 0, -9.81]
  payload: {mass: 5, cog: [0, 0, 60], inertia: [20000, 20000, 8000, 0, 0, 0]}
compliance:
  joints: {j1: "8e4 N*m/rad", j2: "8e4 N*m/rad", j3: "5e4 N*m/rad",
           j4: "1.5e4 N*m/rad", j5: "1.5e4 N*m/rad", j6: "1e4 N*m/rad"}
  beams:
    - links: [j2, j3, j4]
      material: {E: "70 GPa", G: "26 GPa"}
      section: {tube: {d: 80, t: 5}}
trajectory:
  kind: joint-waypoints
  points:
    - [0, 0, 0, 0, 0, 0]
    - [30, -20, 10, 0, 45, 0]
    - [60, -45, 30, 20, 30, 90]
  steps: 50
  dt: 0.02
sampling: {samples: 20000, seed: 7, method: random}
model: exact
output:
  cloud: {samples: 2000}
checks:
  - "dpos_mm.p99 < 1.5"
  - "drot_rad.max < 0.004"
