name: legyboh_box
kind: box
dims:
- 0.07964
- 0.049116
- 0.140602
texture: legyboh_box.png
brand: DUBUR
regions:
  front:
    rect_px:
    - 4
    - 4
    - 218
    - 384
    shared: null
    plain: false
  back:
    rect_px:
    - 230
    - 4
    - 218
    - 384
    shared: null
    plain: false
  side_left:
    rect_px:
    - 456
    - 4
    - 134
    - 384
    shared: null
    plain: false
  side_right:
    rect_px:
    - 598
    - 4
    - 134
    - 384
    shared: null
    plain: false
  top:
    rect_px:
    - 4
    - 396
    - 384
    - 237
    shared: null
    plain: false
  bottom:
    rect_px:
    - 396
    - 396
    - 384
    - 237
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
