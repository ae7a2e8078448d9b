name: rogeg_bottle
kind: bottle
dims:
- 0.031383
- 0.188797
- 0.011988
texture: rogeg_bottle.png
brand: TUHIF
regions:
  front:
    rect_px:
    - 4
    - 4
    - 365
    - 384
    shared: null
    plain: false
  back:
    rect_px:
    - 377
    - 4
    - 365
    - 384
    shared: null
    plain: false
  plain:
    rect_px:
    - 750
    - 4
    - 32
    - 32
    shared: null
    plain: true
  lid:
    rect_px:
    - 790
    - 4
    - 32
    - 32
    shared: null
    plain: true
  top:
    rect_px:
    - 4
    - 396
    - 384
    - 384
    shared: null
    plain: false
  bottom:
    rect_px:
    - 396
    - 396
    - 384
    - 384
    shared: null
    plain: false
  shoulder:
    rect_px:
    - 4
    - 788
    - 384
    - 99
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
- face: shoulder
  region: shoulder
  normal:
  - 0
  - 0
  - 1
