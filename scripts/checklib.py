"""Shared by scripts/check_blender.py and scripts/check_usd.py: the PASS/FAIL ledger, the documented
rotation maths and the mesh volume. Imported from the scripts' own folder."""
import math
import sys

import numpy as np

passed = 0
failed = 0


def check(ok, what, detail=""):
    """Records and prints one check; returns `ok`."""
    global passed, failed
    if ok:
        passed += 1
    else:
        failed += 1
    print(f"{'PASS' if ok else 'FAIL'} {what}{': ' + detail if detail else ''}", flush=True)
    return ok


def finish():
    """Prints `N passed, M failed` and exits non-zero on any failure (or when nothing was checked)."""
    print(f"{passed} passed, {failed} failed", flush=True)
    sys.exit(1 if failed or not passed else 0)


def quat_to_mat(w, x, y, z):
    """3×3 rotation matrix (column vectors, as glTF/glam) of a quaternion (w, x, y, z), normalised first."""
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def yxz_angles(r):
    """(flexion, axial, lateral) in degrees of R = Ry(axial)·Rx(flexion)·Rz(lateral) (the order ARCHITECTURE.md states)."""
    flex = math.asin(max(-1.0, min(1.0, -r[1, 2])))
    axial = math.atan2(r[0, 2], r[2, 2])
    lateral = math.atan2(r[1, 0], r[1, 1])
    return np.degrees([flex, axial, lateral])


RELAX_SIGMA = 25.0  # degrees: spinerig's relax::SIGMA


def relax_example(name):
    """The sums (F, A, L) a relax shape's name `relax_<F>_<A>_<L>` states (`p<deg>` / `m<deg>`), or None."""
    parts = name.split("_")
    if parts[0] != "relax" or len(parts) != 4 or any(p[:1] not in ("p", "m") for p in parts[1:]):
        return None
    try:
        return np.array([(-1.0 if p[0] == "m" else 1.0) * float(p[1:]) for p in parts[1:]])
    except ValueError:
        return None


def relax_weights(rest, at, examples):
    """The relax shapes' weights as spinerig defines them, computed here independently: Gaussian
    radial-basis interpolation (σ = RELAX_SIGMA) over the sums from rest, the rest pose an example with
    no shape, clamped to [0, 1]."""
    pts = np.array([np.zeros(3)] + [np.asarray(e, float) - rest for e in examples])
    phi = lambda d2: np.exp(-d2 / (2.0 * RELAX_SIGMA ** 2))  # noqa: E731
    big = phi(((pts[:, None, :] - pts[None, :, :]) ** 2).sum(-1))
    x = np.linalg.solve(big, phi(((pts - (np.asarray(at, float) - rest)) ** 2).sum(-1)))
    return np.clip(x[1:], 0.0, 1.0)


def rot(axis, deg):
    """3×3 rotation about the x, y or z axis by `deg` degrees (column vectors)."""
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return {
        "x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
        "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
        "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
    }[axis]


def self_test():
    """The YXZ split inverts the composition R = Ry(axial)·Rx(flexion)·Rz(lateral) (guards the maths the
    checks rely on)."""
    f, a, l = 23.0, -41.0, 12.5
    split = bool(np.allclose(yxz_angles(rot("y", a) @ rot("x", f) @ rot("z", l)), [f, a, l], atol=1e-9))
    # The relax weights interpolate: 1 at their own example, 0 at the other and at rest.
    rest, ex = np.array([-9.8, 0.0, 0.0]), [relax_example("relax_p18_p85_m68"), relax_example("relax_m10_p85_m45")]
    relax = np.allclose(relax_weights(rest, ex[0], ex), [1, 0], atol=1e-9) and np.allclose(relax_weights(rest, rest, ex), 0, atol=1e-9)
    return split and relax and relax_example("flex_T1_T2") is None


def volume(co, tri, loops):
    """Signed volume enclosed by the triangles `tri` over points `co`, every boundary loop capped by a fan
    to its centroid (a closed surface has none; a separate open ring, as in the slices skin, becomes a
    capped tube)."""
    a, b, c = co[tri[:, 0]], co[tri[:, 1]], co[tri[:, 2]]
    vol = float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum())
    for loop in loops:
        p = co[loop]
        q = np.roll(p, -1, axis=0)
        centre = p.mean(axis=0)
        vol += float(np.einsum("ij,ij->i", q, np.cross(p, np.broadcast_to(centre, p.shape))).sum())
    return vol / 6.0


def weld(co, tri, decimals=6):
    """`tri` with every vertex replaced by the first vertex at the same position (rounded to
    `decimals` of a metre): split UV seams (one position, two vertices) do not open the surface."""
    first = {}
    ids = np.array([first.setdefault(tuple(np.round(p, decimals)), i) for i, p in enumerate(co)])
    return ids[tri]


def boundary_loops(tri):
    """(boundary loops, non-manifold) of a triangle list: each loop is a list of vertex indices following
    the boundary edges of their triangles, so a fan (v_{i+1}, v_i, centre) caps it with the surface's
    orientation; non-manifold is true when an edge is shared by more than two triangles."""
    count, nxt = {}, {}
    for t in tri:
        for u, v in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])):
            key = (min(u, v), max(u, v))
            count[key] = count.get(key, 0) + 1
    for t in tri:
        for u, v in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])):
            if count[(min(u, v), max(u, v))] == 1:
                nxt[int(u)] = int(v)
    loops, seen = [], set()
    for u0 in list(nxt):
        if u0 in seen:
            continue
        loop, u = [], u0
        while u not in seen and u in nxt:
            seen.add(u)
            loop.append(u)
            u = nxt[u]
        loops.append(loop)
    return loops, any(c > 2 for c in count.values())
