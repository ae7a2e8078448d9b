name: kesipa_bottle
kind: bottle
dims:
- 0.037371
- 0.237933
- 0.014567
texture: kesipa_bottle.png
brand: HUVY
regions:
  front:
    rect_px:
    - 4
    - 4
    - 345
    - 384
    shared: null
    plain: false
  back:
    rect_px:
    - 357
    - 4
    - 345
    - 384
    shared: null
    plain: false
  plain:
    rect_px:
    - 710
    - 4
    - 32
    - 32
    shared: null
    plain: true
  lid:
    rect_px:
    - 750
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
    - 105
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
