"""The demo's overlay figure: its title (the scenario's whole description) and every panel
label lie inside the figure, on the longest description any scenario has."""
import numpy as np
import pytest
import xarray as xr
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.text import Text

from hydroflex import experiments as E
from hydroflex.demo import SIGNALS, overlay_figure


def _run(scale):
    t = np.linspace(0.0, 10.0, 101)
    return xr.Dataset({name: ("time", scale * np.sin(t)) for name, *_ in SIGNALS},
                      coords={"time": t})


@pytest.mark.parametrize("machine", E.MACHINES)
def test_title_and_labels_fit(machine):
    longest = max((E.scenario(n) for n in E.scenario_names()), key=lambda s: len(s.description))
    title = f"{machine}, {longest.name}: {longest.description}"
    fig = overlay_figure({False: _run(1.0), True: _run(0.5)}, title)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    box = fig.bbox
    titles = [t for t in fig.findobj(Text) if t.get_text().replace("\n", " ") == title]
    assert len(titles) == 1, "no title drawn"
    # the title and the axis labels (tick labels are placed by matplotlib inside the axes' row)
    texts = titles + [lab for ax in fig.axes for lab in (ax.xaxis.label, ax.yaxis.label)
                      if lab.get_text()]
    outside = []
    for t in texts:
        b = t.get_window_extent(canvas.get_renderer())
        if b.x0 < box.x0 - 0.5 or b.x1 > box.x1 + 0.5 or b.y0 < box.y0 - 0.5 or b.y1 > box.y1 + 0.5:
            outside.append(t.get_text())
    assert not outside, f"cut off at the figure's edge: {outside}"
