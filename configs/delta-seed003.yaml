# The Delta robot study of seed 003 (Error analysis of Delta parallel robots based on
# screw theory): active arm La = 400 mm, passive rods Lb = 950 mm, each error source at
# 0.1 mm / 0.1 deg.  The paper does not give R, r, a1, a2; R = 200, r = 50, a1 = a2 = 40
# reach every pose of its workspace scans (X and Y in [-600, 600] mm at z = 800, Z in
# [650, 1000] mm on the axis): the arm angles stay in [-22, 75] deg (`screwerr validate`).
#
# `screwerr run` runs every source at once (the paper's combined case);
# `screwerr sweep` runs one point per error source, then the combined case scaled to
# 0.025, 0.05, 0.075 and 0.1 (docs/seed003.md sets the results beside the paper's).
name: delta-seed003
units: {length: mm, angle: deg}
mechanism: {kind: delta, R: 200, r: 50, La: 400, Lb: 950, a1: 40, a2: 40}
tolerances:
  - {name: R,  source: structural, chains: all, distribution: fixed, params: {R: 0.1}}
  - {name: r,  source: structural, chains: all, distribution: fixed, params: {r: 0.1}}
  - {name: La, source: structural, chains: all, distribution: fixed, params: {La: 0.1}}
  - {name: Lb, source: structural, rods: all,   distribution: fixed, params: {Lb: 0.1}}
  - {name: a1, source: structural, chains: all, distribution: fixed, params: {a1: 0.1}}
  - {name: a2, source: structural, chains: all, distribution: fixed, params: {a2: 0.1}}
  - {name: theta-c1, source: actuation, chains: [c1], distribution: fixed, value: 0.1}
  - {name: theta-c2, source: actuation, chains: [c2], distribution: fixed, value: 0.1}
  - {name: theta-c3, source: actuation, chains: [c3], distribution: fixed, value: 0.1}
  - {name: balls, source: ball-clearance, balls: all, value: 0.1}    # in contact, random direction
trajectory:
  kind: file                       # X scan, Y scan (z = 800), then Z scan on the axis
  path: data/delta-axes.csv
sampling: {samples: 1000, seed: 3}
model: both
checks:
  - "dpos_mm.max < 2.5"
sweep:
  mode: zip
  keys:                   # R  r  La  Lb  a1  a2  c1  c2  c3 balls | all x 0.025 .. 0.1
    tolerances.0.params.R:  [0.1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0.025, 0.05, 0.075, 0.1]
    tolerances.1.params.r:  [0, 0.1, 0, 0, 0, 0, 0, 0, 0, 0, 0.025, 0.05, 0.075, 0.1]
    tolerances.2.params.La: [0, 0, 0.1, 0, 0, 0, 0, 0, 0, 0, 0.025, 0.05, 0.075, 0.1]
    tolerances.3.params.Lb: [0, 0, 0, 0.1, 0, 0, 0, 0, 0, 0, 0.025, 0.05, 0.075, 0.1]
    tolerances.4.params.a1: [0, 0, 0, 0, 0.1, 0, 0, 0, 0, 0, 0.025, 0.05, 0.075, 0.1]
    tolerances.5.params.a2: [0, 0, 0, 0, 0, 0.1, 0, 0, 0, 0, 0.025, 0.05, 0.075, 0.1]
    tolerances.6.value:     [0, 0, 0, 0, 0, 0, 0.1, 0, 0, 0, 0.025, 0.05, 0.075, 0.1]
    tolerances.7.value:     [0, 0, 0, 0, 0, 0, 0, 0.1, 0, 0, 0.025, 0.05, 0.075, 0.1]
    tolerances.8.value:     [0, 0, 0, 0, 0, 0, 0, 0, 0.1, 0, 0.025, 0.05, 0.075, 0.1]
    tolerances.9.value:     [0, 0, 0, 0, 0, 0, 0, 0, 0, 0.1, 0.025, 0.05, 0.075, 0.1]
