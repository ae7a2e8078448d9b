name: mytu_box
kind: box
dims:
- 0.070113
- 0.047359
- 0.182082
texture: mytu_box.png
brand: SYBO
regions:
  front:
    rect_px:
    - 4
    - 4
    - 148
    - 384
    shared: null
    plain: false
  back:
    rect_px:
    - 160
    - 4
    - 148
    - 384
    shared: null
    plain: false
  side_left:
    rect_px:
    - 316
    - 4
    - 100
    - 384
    shared: null
    plain: false
  side_right:
    rect_px:
    - 424
    - 4
    - 100
    - 384
    shared: null
    plain: false
  top:
    rect_px:
    - 532
    - 4
    - 384
    - 259
    shared: null
    plain: false
  bottom:
    rect_px:
    - 4
    - 396
    - 384
    - 259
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
