# 3-RUPU parallel mechanism with the C-A chain, the mechanism of seed 002 (Stiffness
# modeling of a family of 6-DoF 3-RUPU parallel mechanisms based on screw theory): three
# limbs, each an actuated swing link (R about the vertical at the base, length ls), a U
# joint whose second axis runs along the actuated extendible link (the C joint: it keeps
# the linkage plane vertical), the extendible link (P) and a U joint at the platform (A).
# Two actuators per limb, six in all: c<i>.swing and c<i>.extend.  The geometry is the
# paper's: base radius R = 150 mm, platform radius r = 50 mm, joints 120 deg apart on
# both, swing link ls = 50 mm.  The paper gives no height; 120 mm is our choice (the
# extendible links are then 130 mm long at home, swing links pointing at the centre).
#
# Trajectory: the platform centre on a 5 x 5 grid over x, y in ±20 mm (10 mm pitch) at
# two heights, z = 110 and 130 mm, orientation level (50 poses; the swing angles stay
# within ±17 deg, the extendible links within 112..152 mm, see `screwerr validate`).
# What to look at: the error is largest at the grid corners at the lower height (the
# `max at pose` column; summary.csv has every pose), and the contribution table: the
# swing angles (±0.01 deg on the 50 mm swing link, ±8.7 um at its end) give about 64 %
# of the mean square |dp|, the swing-joint play (10 H7/g6) 23 %, the link lengths 12 %,
# the extension drives (±5 um) 1 %; for |dr| the link lengths (mostly le) lead with
# about 50 %.  Expect |dp| p99 about 0.033 mm and |dr| p99 about 0.6 mrad.
name: rupu
units: {length: mm, angle: deg}
mechanism:
  kind: rupu
  R: 150
  r: 50
  ls: 50
  height: 120                   # platform centre above the base at home (our choice)
tolerances:
  - name: links                 # base and platform radii, swing and extendible links
    source: structural
    chains: all
    params: {R: "±0.02 mm", r: "±0.02 mm", ls: "±0.02 mm", le: "±0.02 mm"}
  - name: swing-drives          # encoder error of the swing motors
    source: actuation
    actuators: [c1.swing, c2.swing, c3.swing]
    value: {tol: "0.01 deg", distribution: uniform}
  - name: extend-drives         # ball-screw error of the extendible links
    source: actuation
    actuators: [c1.extend, c2.extend, c3.extend]
    value: {tol: "5 um", distribution: uniform}
  - name: swing-bearings        # play of the three swing joints
    source: clearance
    joints: [c1.swing, c2.swing, c3.swing]
    fit: "10 H7/g6"
trajectory:
  kind: cartesian-grid          # platform centre positions, x slowest, z fastest
  x: {from: -20, to: 20, steps: 5}
  y: {from: -20, to: 20, steps: 5}
  z: [110, 130]
  rpy: [0, 0, 0]
sampling: {samples: 2000, seed: 2}
model: both
checks:
  - "dpos_mm.p99 < 0.05"
  - "drot_rad.p99 < 0.001"
