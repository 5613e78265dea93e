"""Write docs/loader_side_view.png: the wheel loader (loader_prop) at its carry position.

    python docs/make_loader_drawing.py        (from the repository root; about 5 s)

The model starts at its own initialisation (static equilibrium at the carry position: boom
20 deg below horizontal, tool level, valves closed); the drawing is made from the simulated
frame positions after one 1 us step (hydroflex.draw).
"""
import math
import pathlib

import matplotlib

matplotlib.use("Agg")

from hydroflex.draw import draw, result_for_drawing  # noqa: E402
from hydroflex.machines.loader import loader_prop  # noqa: E402

OUT = pathlib.Path(__file__).resolve().parent / "loader_side_view.png"


def main():
    ds = result_for_drawing(loader_prop())
    boom = math.degrees(float(ds["boom_joint.phi_rel"][0]))
    tool = math.degrees(float(ds["attachment.phi"][0]))
    pitch = math.degrees(float(ds["pitch.phi_rel"][0]))
    title = (f"loader-prop at rest, carry position: boom {boom:.1f} deg, tool {tool:.1f} deg, "
             f"pitch {pitch:.3f} deg (init: {ds.attrs['init']})")
    draw(ds, out=OUT, title=title)
    print(f"{title}\nwrote {OUT}")


if __name__ == "__main__":
    main()
