"""``taichi-flutter build PARAMS.toml -o MODEL.toml [--json OUT]``: suspension-bridge builder + dead-load
form finding (``docs/bridge-builder.md``)."""

from __future__ import annotations

from taichi_flutter.commands._common import write_json


def register(sub):
    p = sub.add_parser("build", help="build a suspension-bridge model from builder parameters (with form finding)")
    p.add_argument("params", help="builder parameters (bridge.toml, docs/bridge-builder.md)")
    p.add_argument("-o", "--output", required=True, metavar="MODEL.toml", help="model file to write")
    p.add_argument("--json", default=None, metavar="PATH", help="write the build report as JSON")
    p.add_argument("--no-form-finding", action="store_true",
                   help="write the design-state model without the large-deformation corrections and initial state")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=run)


def model_counts(model) -> dict:
    tr = model.trusses
    return {"nodes": int(model.n_nodes), "beams": int(len(model.beams)), "trusses": int(len(tr)),
            "rigid_link_slaves": int(len(model.rigid_links)),
            "elements": int(len(model.beams) + len(tr)),
            "elements_incl_rigid_links": int(len(model.beams) + len(tr) + len(model.rigid_links))}


def run(args):
    import time

    from taichi_flutter.bridge.builder import build_from_file
    from taichi_flutter.model.toml_io import save_model

    t0 = time.perf_counter()
    log = None if args.quiet else (lambda msg: print(f"  {msg}"))
    if not args.quiet:
        print(f"building {args.params}")
    model, report = build_from_file(args.params, form_find=not args.no_form_finding, log=log)
    save_model(model, args.output)
    counts = model_counts(model)
    elapsed = time.perf_counter() - t0
    if not args.quiet:
        print(f"{model.name}: {counts['nodes']} nodes, {counts['beams']} beams, {counts['trusses']} trusses, "
              f"{counts['rigid_link_slaves']} rigid-link slaves -> {args.output} ({elapsed:.1f} s)")
        if "girder_elevation_error_max" in report:
            print(f"  form finding: girder {report['girder_elevation_error_max'] * 1e3:.3f} mm, sag "
                  f"{report['cable_sag_error_max'] * 1e3:.3f} mm, tower-top unbalance "
                  f"{report['tower_top_horizontal_unbalance_max']:.4g} N, hanger-force sum error "
                  f"{report['hanger_force_sum_error']:.2e} of the deck weight, {report['iterations']} iterations")
    ff = {k: v for k, v in report.items()}
    write_json(args.json, {"model": model.name, "params": args.params, "output": args.output, "counts": counts,
                           "form_finding": ff, "run_time_s": elapsed,
                           "units": {"lengths": "m", "forces": "N", "times": "s"}})
    return 0
