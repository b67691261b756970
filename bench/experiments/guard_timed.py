import time, numpy as np, kinik, sys
import kinik.compiled as kc
sys.path.insert(0, "/work/main")
from bench.collisions import panda_cell, kinova_cell, targets, Verdict, MARGIN
n = int(sys.argv[1]) if len(sys.argv) > 1 else 100
for name, cell in (("panda", panda_cell), ("kinova_j2n6s300", kinova_cell)):
    robot = kinik.load(name)
    scene = cell()
    verdict = Verdict(robot, scene, MARGIN)
    uni, near = targets(robot, scene, n, 0)
    kinik.solve(robot, uni[0].homogeneous, scene=scene, self_collision=True, margin=MARGIN)
    for setname, Ts in (("uniform", uni), ("near", near)):
        stats = {True: [], False: []}
        for T in Ts:
            for g in (True, False):
                kc.LM = 0 if g else -1
                t = time.perf_counter()
                r = kinik.solve(robot, T.homogeneous, scene=scene, self_collision=True, margin=MARGIN, timeout=0.005, restarts=10**6)
                dt = time.perf_counter() - t
                stats[g].append((dt, r.starts, verdict.success(r.q, T) and r.success, r.success))
        for g in (True, False):
            a = np.array(stats[g], dtype=float)
            multi = a[:, 1] > 1
            print(f"{name:16s} {setname:8s} guard={g!s:5s} success {a[:,2].mean()*100:5.1f}% claimed {a[:,3].mean()*100:5.1f} median {np.median(a[:,0])*1e3:.3f} ms p90 {np.percentile(a[:,0],90)*1e3:.3f} mean starts {a[:,1].mean():.2f}  | multi-start targets {multi.sum()}: their median {np.median(a[multi,0])*1e3 if multi.any() else 0:.3f} ms starts {a[multi,1].mean() if multi.any() else 0:.2f}")
