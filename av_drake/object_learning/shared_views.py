"""Which test views show only the faces an object shares with others (the learning table's
"shared views" share), from each mesh's ``faces.yaml`` manifest."""

import numpy as np
import yaml

from av_drake.station.objects import load_object_set


def shows_only_shared(manifest: dict, v) -> bool:
    """True when a view from direction ``v`` (3,) (object frame) shows no face unique to the object.

    A box face is seen when its normal is within ~75 deg of ``v`` (``n . v > 0.25``); a
    wrapped label's own arc is seen when a part of it faces the camera within 60 deg of
    azimuth, unless the view is along the axis (``|v_z| > 0.9``: the lid only).
    """
    regions = manifest["regions"]
    v = np.asarray(v, float)
    own_seen = False
    for face in manifest["faces"]:
        region = regions[face["region"]]
        unique = not region["shared"] and not region["plain"]
        if not unique:
            continue
        if "normal" in face:
            own_seen |= float(np.dot(face["normal"], v)) > 0.25
        elif "azimuth_turns" in face and abs(v[2]) < 0.9:
            a0, a1 = face["azimuth_turns"]
            phi = np.arctan2(v[1], v[0]) / (2 * np.pi)
            mid, half = 0.5 * (a0 + a1), 0.5 * (a1 - a0)
            dist = abs((phi - mid + 0.5) % 1.0 - 0.5)
            own_seen |= dist < half + 60.0 / 360.0
    return not own_seen


def shared_view_share(object_set, names, data) -> dict | None:
    """Share of the test views that show only shared (or plain) faces, from each mesh's ``faces.yaml``."""
    specs = {s.name: s for s in load_object_set(object_set)}
    total = shared = 0
    per, all_flags = {}, []
    for n in names:
        f = specs[n].mesh.parent / "faces.yaml"
        if not f.is_file():
            return None
        manifest = yaml.safe_load(f.read_text())
        flags = [shows_only_shared(manifest, v) for v in data[(n, "test")]["view_dirs"]]
        all_flags += [bool(x) for x in flags]
        per[n] = float(np.mean(flags)) if flags else None
        total, shared = total + len(flags), shared + int(np.sum(flags))
    return {"fraction": shared / total if total else None, "per_object": per, "flags": all_flags}
