"""Timing shared by the Open3D peer scripts (run by `parallax bench points`)."""
import time


def best_ms(f, reps):
    """Best wall time of `reps` calls of f in ms, and the last result."""
    best, out = 1e30, None
    for _ in range(reps):
        t0 = time.perf_counter()
        out = f()
        best = min(best, (time.perf_counter() - t0) * 1e3)
    return best, out
