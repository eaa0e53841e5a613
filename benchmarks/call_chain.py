"""The calls of the dashboard's own code from a key press on a slider to the first new curve.

A dashboard is built outside a served page (every stage runs in the caller's thread, so one stack holds the whole
path), the lam slider moves one step, and a profile hook records every call of a function defined under ``app/``
until the model's ``outlet`` source first holds the new run.  Printed:

* **chain**: the functions on the stack at that moment, outermost first, plus the ones on the stack when fbr_core's
  run of the new settings was entered (the path the press takes: each is one call on the way);
* **all**: every call of the app's code in between (helpers that returned before the curve included).

Run from the repository root::

    .venv/bin/python benchmarks/call_chain.py [--old]

``--old`` measures a checkout from before the dashboard was split into views (``app/layout.py``).
"""

from __future__ import annotations

import argparse
import inspect
import pathlib
import sys
import threading

ROOT = pathlib.Path(__file__).resolve().parent.parent
APP = str(ROOT / "app") + "/"


def _ours(frame) -> bool:
    return frame.f_code.co_filename.startswith(APP)


def _stack(frame) -> list:
    out = []
    while frame is not None:
        if _ours(frame):
            out.append(f"{pathlib.Path(frame.f_code.co_filename).relative_to(ROOT)}:{frame.f_code.co_qualname}")
        frame = frame.f_back
    return out[::-1]


def measure(old: bool) -> dict:
    sys.path.insert(0, str(ROOT))
    from fbr_core.experiment import runner

    if old:
        from app.layout import Dashboard

        d = Dashboard(query={"scenario": "fig5"})
        slider, outlet = d.controls["lam"], d.plots.outlet
    else:
        from app.page import Dashboard

        d = Dashboard(query={"scenario": "fig5"})
        slider, outlet = d.sidebar.controls["lam"], d.views[0].outlet
    calls, at_run, at_curve = [], [], []
    recording = threading.Event()

    def profile(frame, event, arg):
        if recording.is_set() and event == "call" and _ours(frame):
            calls.append(frame.f_code.co_qualname)

    original = runner.run_closed_loop

    def entered(*args, **kwargs):
        if recording.is_set() and not at_run:
            at_run.extend(_stack(inspect.currentframe().f_back))
        return original(*args, **kwargs)

    def changed(attr, old_value, new_value):
        if recording.is_set() and not at_curve:
            at_curve.extend(_stack(inspect.currentframe().f_back))
            recording.clear()

    outlet.on_change("data", changed)
    for module in list(sys.modules.values()):
        if getattr(module, "run_closed_loop", None) is original and module.__name__.startswith("app"):
            module.run_closed_loop = entered
    sys.setprofile(profile)
    recording.set()
    slider.value = round(slider.value + slider.step, 6)
    sys.setprofile(None)
    split = next((i for i, (a, b) in enumerate(zip(at_run, at_curve)) if a != b), min(len(at_run), len(at_curve)))
    chain = at_curve[:split] + at_run[split:] + at_curve[split:]
    return {"chain": chain, "all": calls, "files": sorted({c.split(":")[0] for c in chain})}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", action="store_true", help="a checkout with app/layout.py")
    args = ap.parse_args(argv)
    out = measure(args.old)
    print(f"chain: {len(out['chain'])} calls in {len(out['files'])} files")
    for i, c in enumerate(out["chain"], 1):
        print(f"  {i:2d}. {c}")
    print(f"all calls of the app's code from the press to the curve: {len(out['all'])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
