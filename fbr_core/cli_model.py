"""``fbr model PATH``: a model file read, checked and described (components, parameters, reactions, checks).

The same checks as ``--set model=file:PATH`` (exit 2 with the one line
naming the file, the key and the fault); on success the network in the
paper's form: which components are fixed and which flow, every rate with
its unit, the yield matrix, what was balanced, and the warnings.
"""

from __future__ import annotations

import json

from fbr_core.model.file_checks import conserved_quantities, rate_units
from fbr_core.model.files import PREFIX, load_model

__all__ = ["add_model_parser", "cmd_model", "describe"]


def add_model_parser(sub, keys: dict) -> None:
    """The ``fbr model`` subcommand."""
    mp = sub.add_parser("model", help="check a model file and describe its network", **keys)
    mp.add_argument("path", metavar="PATH.toml", help="the model file (TOML), e.g. models/tfbbr.toml")
    mp.add_argument("--json", action="store_true", help="the description as JSON")
    mp.set_defaults(func=cmd_model)


def describe(reference: str) -> dict:
    """The description of the model file ``file:PATH`` (loaded and checked), as plain data."""
    model = load_model(reference)
    cm = model.checked
    text = cm.text
    units = rate_units(cm)
    comps = [{"name": c.name, "phase": c.phase, "unit": c.unit, **({"content": c.content} if c.content else {})}
             for c in text.components]
    params = [{"name": p.name, "value": p.value, "unit": p.unit, "min": p.lo, "max": p.hi,
               "description": p.description} for p in text.parameters]
    reactions = [{"name": r.name, "rate": r.rate, "unit": u, "yields": {k: str(v) for k, v in r.yields.items()}}
                 for r, u in zip(text.reactions, units)]
    return {"model": reference, "name": text.name, "description": text.description, "source": text.source,
            "A": text.A, "H": text.H, "components": comps, "parameters": params, "reactions": reactions,
            "balanced": list(conserved_quantities(cm)), "death_rate": text.death_rate,
            "warnings": list(model.warnings), "sha256": model.digest}


def cmd_model(args) -> None:
    d = describe(PREFIX + args.path)
    if args.json:
        print(json.dumps(d, indent=1))
        return
    print(f"{d['name']} ({args.path}): {d['description']}")
    if d["source"]:
        print(f"source: {d['source']}")
    print(f"bed: A = {d['A']:g} m^2, H = {d['H']:g} m")
    flowing = [c["name"] for c in d["components"] if c["phase"] == "flowing"]
    for c in d["components"]:
        role = " (controlled and measured: Sin0/Sin1, S_out)" if flowing and c["name"] == flowing[0] else ""
        print(f"  {c['phase']:8s} {c['name']} [{c['unit']}]{role}")
    for p in d["parameters"]:
        hi = "inf" if p["max"] is None else f"{p['max']:g}"
        print(f"  parameter {p['name']} = {p['value']:g} {p['unit']}  in [{p['min']:g}, {hi}]  {p['description']}")
    for r in d["reactions"]:
        yields = ", ".join(f"{k} {v}" for k, v in r["yields"].items())
        print(f"  reaction {r['name']}: {r['rate']}  [{r['unit']}]  yields: {yields}")
    balanced = ", ".join(d["balanced"]) or "none declared (no component gives a content)"
    print(f"checks: names, units (yield x rate = component unit per hour, factor 1) and balances ({balanced}): ok")
    print(f"death rate for the observers: {d['death_rate'] or 'none ([control] death_rate): open loop and PI only'}")
    for w in d["warnings"]:
        print(f"warning: {w}")
