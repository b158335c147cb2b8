"""Pre-integration's limit on silicon, in one dimension: the emission-absorption integral along single rays
with the value taken as linear between N segment ends (what compositing="preintegrated" integrates exactly)
against the same with each segment also split at every cell face it crosses, both against 4000 point
samples of the exact trilinear path. Unshaded (I = c). Not part of the tests; docs/accuracy.md quotes it.

    python benchmarks/face_split.py      # about 5 minutes on one core
"""
import sys, numpy as np
sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[1] / "tests"))
import reference as ref
from vrwarp.studies.scenes import silicon_scene
sc = silicon_scene()
vol, tf = sc.volume, sc.transfer
axes = vol.axes(); v = np.asarray(vol.values, np.float64)
L = ref.unit_distance(tf, axes)
lo = np.array([a[0] for a in axes]); hi = np.array([a[-1] for a in axes])
rng = np.random.default_rng(1)
R = 1500
d = np.array([1.0, 0.7, 0.4]); d /= np.linalg.norm(d)
# random rays along d through the box: origins on a plane through the centre
u = np.cross(d, [0, 0, 1.0]); u /= np.linalg.norm(u); w = np.cross(d, u)
c = 0.5 * (lo + hi)
off = rng.uniform(-25, 25, (R, 2))
o = c + off[:, :1] * u + off[:, 1:] * w
def entry_exit(o):
    with np.errstate(divide="ignore"):
        t1 = (lo - o) / d; t2 = (hi - o) / d
    tn = np.max(np.minimum(t1, t2), axis=1); tf_ = np.min(np.maximum(t1, t2), axis=1)
    return tn, tf_
tn, tfar = entry_exit(o)
keep = tfar > tn + 1.0
o, tn, tfar = o[keep], tn[keep], tfar[keep]
def val(p): return ref.trilinear(v, *axes, p)
def composite_linear(ts, vs, sub):
    """emission-absorption along a piecewise-linear value through (ts, vs), integrated with sub sub-samples per piece."""
    C = np.zeros(3); T = 1.0
    for a in range(len(ts) - 1):
        h = (ts[a + 1] - ts[a]) / sub
        if h <= 0: continue
        s = (np.arange(sub) + 0.5) / sub
        vv = vs[a] + (vs[a + 1] - vs[a]) * s
        al = 1 - (1 - np.clip(tf.opacity_at(vv), 0, 1)) ** (h / L)
        col = tf.color_at(vv)
        for k in range(sub):
            C += T * al[k] * col[k]; T *= 1 - al[k]
    return np.append(C, 1 - T)
def faces(t0, t1, oo):
    out = [t0, t1]
    for ax in range(3):
        if abs(d[ax]) < 1e-12: continue
        x = axes[ax]
        ta = (x - oo[ax]) / d[ax]
        out += list(ta[(ta > t0) & (ta < t1)])
    return np.sort(out)
res = {}
for N in (12, 24, 48):
    errs = {"preint": [], "face": []}
    for r in range(len(o)):
        t0, t1 = tn[r], tfar[r]
        # reference: 4000 point samples on the exact value path
        tt = np.linspace(t0, t1, 4001)
        refc = composite_linear(tt, val(o[r] + tt[:, None] * d), 1)
        # N segments over the ray's span (planes dt apart), value linear between the ends
        ts = np.linspace(t0, t1, N + 1)
        a = composite_linear(ts, val(o[r] + ts[:, None] * d), 16)
        # face split: ends plus every cell-face crossing
        fs = np.unique(np.concatenate([ts, faces(t0, t1, o[r])]))
        b = composite_linear(fs, val(o[r] + fs[:, None] * d), 8)
        errs["preint"].append(a - refc); errs["face"].append(b - refc)
    for k, e in errs.items():
        mse = np.mean(np.square(e)); res[(N, k)] = 10 * np.log10(1 / mse)
    print(N, "preint-linear %.1f dB  face-split %.1f dB  (rays %d)" % (res[(N, 'preint')], res[(N, 'face')], len(o)), flush=True)
