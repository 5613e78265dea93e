"""Write docs/experiments.md: every scenario on both loaders, open loop vs pressure feedback.

    python docs/make_experiments_table.py        (from the repository root; a few minutes)
"""
import pathlib
import platform

from hydroflex import experiments as E

HEAD = """# The thesis experiments: open loop vs pressure feedback

Every scenario of `hydroflex.experiments.SCENARIOS` on both loaders, each starting at static
equilibrium, under its controller (`hydroflex/machines/controllers.py`) with the feedback off
and on; loader-prop also with command shaping (w_c = 10 rad/s). Metrics after the command
stops (or the load arrives), from `hydroflex.experiments.vibration_metrics`; RTF is simulated
time over the wall time of the closed-loop call on one core ({machine}).

Regenerate with `python docs/make_experiments_table.py`.
"""


def main():
    rows = E.metrics_table()
    shaped = [E.metrics_row(E.run_scenario("loader-prop", name, True, shaping=True))
              for name in ("lift-tilt", "lower-tilt")]
    text = "\n".join([HEAD.format(machine=platform.processor() or platform.machine()),
                      E.format_table(rows + shaped), ""])
    path = pathlib.Path(__file__).with_name("experiments.md")
    path.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
