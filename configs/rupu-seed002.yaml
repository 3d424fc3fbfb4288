# The 3-RUPU (C-A) of seed 002 (Stiffness modeling of a family of 6-DoF 3-RUPU parallel
# mechanisms based on screw theory, section 5) as a stiffness study.
#
# The paper's geometry and materials: base radius R = 150 mm, platform radius r = 50 mm,
# joints 120 deg apart on both, swing links ls = 50 mm; every link steel, E = 207 GPa,
# G = 80 GPa, I = 4.0e4 mm^4, J = 2.0e4 mm^4.  It gives neither the cross-section area A,
# nor the platform height, nor the extendible links' length: our choices are A = 700 mm^2
# (a 30 mm round bar has I = 4.0e4 mm^4 and A = 707 mm^2), and a platform 300 mm above
# the base at home (extendible links 304 mm), the height at which our X stiffness comes
# near the paper's (docs/seed002.md: it depends on the height almost alone).  As in the paper's
# FE model the drives (the swing R joints and the extendible P joints) are rigid and the
# passive U joints free: the links alone deflect, each a cantilever from its proximal
# joint (seed 002 eq. 16).  docs/seed002.md sets the X, Y, Z stiffness at the initial
# pose beside the paper's Table 4.
#
# Trajectory: the platform centre on a 9 x 9 grid over the x, y section of the
# workspace, x and y in ±40 mm at the home height, level: the stiffness map of the
# paper's Fig. 8 (`screwerr plot` draws it, stiffness_map.png).  The tolerances are the
# structural and drive errors of configs/rupu.yaml, so the run also reports the
# geometric error; with compliance but no loads the error columns stay geometric.
name: rupu-seed002
units: {length: mm, angle: deg}
mechanism:
  kind: rupu
  R: 150
  r: 50
  ls: 50
  height: 300                   # our choice (the paper gives none)
tolerances:
  - name: links
    source: structural
    chains: all
    params: {R: "±0.02 mm", r: "±0.02 mm", ls: "±0.02 mm", le: "±0.02 mm"}
  - name: swing-drives
    source: actuation
    actuators: [c1.swing, c2.swing, c3.swing]
    value: {tol: "0.01 deg", distribution: uniform}
  - name: extend-drives
    source: actuation
    actuators: [c1.extend, c2.extend, c3.extend]
    value: {tol: "5 um", distribution: uniform}
compliance:
  beams:                        # swing links c<i>.swing and extendible links c<i>.link
    - links: all
      material: {E: "207 GPa", G: "80 GPa"}
      section: {A: 700, Iy: 4.0e4, Iz: 4.0e4, J: 2.0e4}
trajectory:
  kind: cartesian-grid          # platform centre positions, x slowest, y fastest
  x: {from: -40, to: 40, steps: 9}
  y: {from: -40, to: 40, steps: 9}
  z: 300
  rpy: [0, 0, 0]
sampling: {samples: 1000, seed: 2}
model: exact
