name: tagy_box
kind: box
dims:
- 0.168374
- 0.064051
- 0.15688
texture: tagy_box.png
brand: GOBIZE
regions:
  front:
    rect_px:
    - 334
    - 4
    - 384
    - 358
    shared: null
    plain: false
  back:
    rect_px:
    - 4
    - 396
    - 384
    - 358
    shared: null
    plain: false
  side_left:
    rect_px:
    - 4
    - 4
    - 157
    - 384
    shared: null
    plain: false
  side_right:
    rect_px:
    - 169
    - 4
    - 157
    - 384
    shared: null
    plain: false
  top:
    rect_px:
    - 396
    - 396
    - 384
    - 146
    shared: null
    plain: false
  bottom:
    rect_px:
    - 4
    - 762
    - 384
    - 146
    shared: null
    plain: false
faces:
- face: +x
  region: front
  normal:
  - 1
  - 0
  - 0
- face: -x
  region: back
  normal:
  - -1
  - 0
  - 0
- face: +y
  region: side_left
  normal:
  - 0
  - 1
  - 0
- face: -y
  region: side_right
  normal:
  - 0
  - -1
  - 0
- face: +z
  region: top
  normal:
  - 0
  - 0
  - 1
- face: -z
  region: bottom
  normal:
  - 0
  - 0
  - -1
