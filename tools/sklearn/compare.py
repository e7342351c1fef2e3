"""scikit-learn's ExtraTreesRegressor on the fits `extra_trees_fits` made and timed.

Same inputs, targets and settings: n_estimators=trees, max_features=1.0 (K = all
inputs), min_samples_split=2, bootstrap=False, every core (n_jobs=-1).
Usage: python3 compare.py DIR ROWS FITS TREES
"""
import sys
import time

import numpy as np
from sklearn.ensemble import ExtraTreesRegressor

d = 3
root, n, fits, trees = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
x = np.fromfile(f"{root}/x.f32", dtype="<f4").reshape(n, d)
ys = np.fromfile(f"{root}/y.f64", dtype="<f8").reshape(fits, n)
t0 = time.perf_counter()
nodes = 0
for k in range(fits):
    m = ExtraTreesRegressor(
        n_estimators=trees,
        max_features=1.0,
        min_samples_split=2,
        bootstrap=False,
        n_jobs=-1,
        random_state=k,
    ).fit(x, ys[k])
    nodes += sum(e.tree_.node_count for e in m.estimators_)
secs = time.perf_counter() - t0
print(f"scikit-learn: {fits} fits of {trees} trees on {n} rows x {d}: {secs:.2f} s "
      f"({nodes / fits:.0f} nodes a fit)")
