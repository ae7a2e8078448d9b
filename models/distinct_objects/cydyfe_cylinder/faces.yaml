name: cydyfe_cylinder
kind: cylinder
dims:
- 0.044707
- 0.080682
- 0.0
texture: cydyfe_cylinder.png
brand: NUPETA
regions:
  front:
    rect_px:
    - 4
    - 396
    - 384
    - 188
    shared: null
    plain: false
  back:
    rect_px:
    - 396
    - 396
    - 384
    - 188
    shared: null
    plain: false
  plain:
    rect_px:
    - 788
    - 4
    - 32
    - 32
    shared: null
    plain: true
  lid:
    rect_px:
    - 828
    - 4
    - 32
    - 32
    shared: null
    plain: true
  top:
    rect_px:
    - 4
    - 4
    - 384
    - 384
    shared: null
    plain: false
  bottom:
    rect_px:
    - 396
    - 4
    - 384
    - 384
    shared: null
    plain: false
faces:
- face: label_own_arc
  region: front
  azimuth_turns:
  - -0.25
  - 0.25
- face: label_back_arc
  region: back
  azimuth_turns:
  - 0.25
  - 0.75
- face: top
  region: top
  normal:
  - 0
  - 0
  - 1
- face: bottom
  region: bottom
  normal:
  - 0
  - 0
  - -1
