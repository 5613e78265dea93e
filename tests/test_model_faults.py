"""Issue 25 items 5, 6 and 9: singular and odd models, exact CSV, inputs and parameters."""
import numpy as np
import pandas as pd

import hydroflex
from hydroflex import simulate


def test_csv_round_trips_every_float_bit_for_bit(tmp_path):
    """t0 = 1e6 with dt = 1e-4: %.10g wrote 11 distinct time stamps for 101 rows; every float
    column must read back (numpy) to the very same doubles."""
    ds = simulate(hydroflex.load_model("rig"), t0=1e6, t_end=1e6 + 0.01, dt=1e-4)
    path = hydroflex.to_csv(ds, tmp_path / "rig.csv")
    back = pd.read_csv(path, float_precision="round_trip")
    t = back["time"].to_numpy()
    assert len(t) == 101 and np.unique(t).size == 101
    for name in ["time", "x", "v", "p"]:
        want = ds[name].values.astype(float)
        np.testing.assert_array_equal(back[name].to_numpy().view(np.int64), want.view(np.int64))
    # numpy's own reader too (an independent parser)
    raw = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(raw[:, 0].view(np.int64), ds["time"].values.view(np.int64))
