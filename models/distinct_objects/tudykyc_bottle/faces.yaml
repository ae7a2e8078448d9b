name: tudykyc_bottle
kind: bottle
dims:
- 0.035518
- 0.241175
- 0.012295
texture: tudykyc_bottle.png
brand: BESE
regions:
  front:
    rect_px:
    - 4
    - 4
    - 323
    - 384
    shared: null
    plain: false
  back:
    rect_px:
    - 335
    - 4
    - 323
    - 384
    shared: null
    plain: false
  plain:
    rect_px:
    - 666
    - 4
    - 32
    - 32
    shared: null
    plain: true
  lid:
    rect_px:
    - 706
    - 4
    - 32
    - 32
    shared: null
    plain: true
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
