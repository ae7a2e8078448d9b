name: zicy_box
kind: box
dims:
- 0.189886
- 0.062059
- 0.242358
texture: zicy_box.png
brand: ZYGU
regions:
  front:
    rect_px:
    - 4
    - 4
    - 301
    - 384
    shared: null
    plain: false
  back:
    rect_px:
    - 313
    - 4
    - 301
    - 384
    shared: null
    plain: false
  side_left:
    rect_px:
    - 622
    - 4
    - 98
    - 384
    shared: null
    plain: false
  side_right:
    rect_px:
    - 728
    - 4
    - 98
    - 384
    shared: null
    plain: false
  top:
    rect_px:
    - 4
    - 396
    - 384
    - 125
    shared: null
    plain: false
  bottom:
    rect_px:
    - 396
    - 396
    - 384
    - 125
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
