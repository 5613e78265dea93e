"""The closed loop's named layout (hydroflex.loop.LoopLayout): its slices cover the carried
vector and the per-sample data exactly once, and the data matrix puts every table input's line
where the layout says (built here from values that name their own place)."""
import numpy as np

from hydroflex.loop import LoopLayout


def test_slices_partition_acc_and_d():
    lay = LoopLayout(nx=3, nz=2, nd=4, ny=2, nt=2, nc=1, m=5)
    acc = np.arange(lay.acc_size)
    parts = [acc[s] for s in (lay.x, lay.z, lay.xd, lay.y)]
    assert [p.size for p in parts] == [3, 2, 4, 2]
    np.testing.assert_array_equal(np.concatenate(parts), acc)
    np.testing.assert_array_equal(acc[lay.plant], np.r_[parts[0], parts[1]])
    assert lay.acc_offsets == [0, 3, 5, 9, 11]
    d = np.arange(lay.d_size)
    rest = [d[s] for s in (lay.u0, lay.slope, lay.c)]
    assert [r.size for r in rest] == [10, 10, 1]
    np.testing.assert_array_equal(np.concatenate([d[:1], *rest]), d)
    np.testing.assert_array_equal(lay.acc([1, 2, 3], [4, 5], [6, 7, 8, 9], [10, 11]),
                                  np.arange(1, 12))


def test_data_puts_each_line_where_the_layout_says():
    nt, m, N = 2, 3, 4
    lay = LoopLayout(nx=1, nz=0, nd=0, ny=1, nt=nt, nc=2, m=m)
    tk = 0.02 * np.arange(N + 1)
    j = np.arange(N * m)                            # output interval j = k*m + i
    u0 = np.array([1000 + j, 2000 + j], float)      # input q, interval j: (q+1)*1000 + j
    slope = -u0
    C = np.array([10 + np.arange(N + 1), 20 + np.arange(N + 1)], float)
    D = lay.data(tk, u0, slope, C)
    assert D.shape == (lay.d_size, N)
    np.testing.assert_array_equal(D[0], tk[:-1])
    for k in range(N):
        for i in range(m):
            for q in range(nt):
                assert lay.line(D, k, i, q) == ((q + 1) * 1000 + k * m + i,
                                                -((q + 1) * 1000 + k * m + i))
        np.testing.assert_array_equal(D[lay.c, k], [10 + k, 20 + k])
