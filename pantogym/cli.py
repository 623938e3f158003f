"""The ``pantogym`` command: validate, simulate, static, drop-test, configs, convergence, agreement, compare, benchmark, sweep, bench."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from . import __version__
from .config import CONFIG_KINDS, ConfigError
from .package_data import missing_extra

OK = "pass"
FAIL = "FAIL"


def _table(headers: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(headers)]
    line = "  ".join(h.ljust(w) for h, w in zip(headers, widths))
    sep = "  ".join("-" * w for w in widths)
    body = ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
    return "\n".join([line, sep, *body])


def _cmd_validate(args: argparse.Namespace) -> int:
    from .validation import validate_en50318

    results, checks = validate_en50318(model=args.model, progress=False if args.json else None)
    failed = [c for c in checks if not c.passed]
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        rows = [[str(c.speed_kmh), c.quantity, f"{c.value:.2f}", f"{c.low:g} .. {c.high:g}", OK if c.passed else FAIL] for c in checks]
        print(f"EN 50318:2002 reference model (catenary and pantograph en50318-2002), {args.model} model")
        print(_table(["km/h", "quantity", "value", "accepted", "result"], rows))
        print(f"\n{len(checks) - len(failed)} of {len(checks)} quantities inside the accepted ranges")
    return 1 if failed else 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    from .metrics import en50367_checks
    from .simulator import simulate

    result = simulate(
        args.catenary,
        args.pantograph,
        args.speed,
        n_pantographs=args.pantographs,
        spacing_m=args.spacing,
        dt_s=args.dt,
        model=args.model,
        allow_supercritical=args.allow_supercritical,
        disturbances=args.disturbances,
        rng=args.seed,
        progress=False if args.json else None,
        neighbour=args.neighbour,
        contact=args.contact,
        numerical_damping=args.numerical_damping,
    )
    stats = result.statistics()
    if args.json:
        print(json.dumps({"pantographs": stats, "diagnostics": result.diagnostics}, indent=2))
    else:
        keys = list(stats[0])
        rows = [[k] + [f"{s[k]:.2f}" for s in stats] for k in keys]
        tracks = result.pantograph_track if result.pantograph_track is not None else [0] * len(stats)
        headers = ["quantity"] + [f"pantograph {p + 1}" + (" (other track)" if tracks[p] else "") for p in range(len(stats))]
        world = "the ideal line" if args.disturbances is None else f"a line drawn with {args.disturbances!r} (seed {args.seed})"
        print(
            f"{result.catenary} / {result.pantograph} at {args.speed:g} km/h on {world}, evaluation section "
            f"{result.evaluation_range_m[0]:g}-{result.evaluation_range_m[1]:g} m"
        )
        print(_table(headers, rows))
        print("\nEN 50367 checks")
        for p, s in enumerate(stats):
            checks = en50367_checks(s)
            print(f"  pantograph {p + 1}: " + ", ".join(f"{k}: {OK if v else FAIL}" for k, v in checks.items()))
    if args.plot:
        from .plotting import plot_result

        plot_result(result, args.plot)
        if not args.json:
            print(f"\nplot written to {args.plot}")
    return 0


def _cmd_realism(args: argparse.Namespace) -> int:
    from .studies import REALISM_SEEDS, realism_markdown, realism_study

    if args.seeds < 2:
        raise SystemExit("pantogym realism: --seeds must be at least 2 (a spread needs two lines)")
    seeds = tuple(range(REALISM_SEEDS[0], REALISM_SEEDS[0] + args.seeds))
    study = realism_study(seeds=seeds, disturbances=args.disturbances, workers=args.workers, progress=False if args.json else None)
    text = realism_markdown(study)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "realism.json").write_text(json.dumps(study, indent=2))
        (out / "realism.md").write_text(text)
        from .plotting import plot_realism  # matplotlib: the plot extra, named if missing

        plot_realism(study, out / "realism.png")
    print(json.dumps(study, indent=2) if args.json else text)
    return 0


def _cmd_neighbour(args: argparse.Namespace) -> int:
    from .studies import neighbour_study

    rows = neighbour_study(model=args.model)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    headers = ["supports", "km/h", "other train", "sigma (N)", "d sigma", "d max", "d min", "d uplift (mm)", "max |dF| (N)"]
    table = []
    for r in rows:
        where = f"meets at {r['place_m']:g} m" if r["direction"] == "opposite" else f"{r['place_m']:g} m ahead, same way"
        changes = [f"{r[k]:+.2f}" for k in ("sigma_change", "max_change", "min_change", "uplift_support_mm_change")]
        table.append([r["supports"], f"{r['speed_kmh']:g}", where, f"{r['sigma']:.2f}", *changes, f"{r['max_force_change_n']:.2f}"])
    print("EN 50318 catenary on both tracks; the own pantograph's statistics with the other train, and their change from the same")
    print("coupled line without it (d: with minus without; max |dF|: the 20 Hz-filtered force's largest change in the evaluation section)")
    print(_table(headers, table))
    return 0


def _cmd_contact(args: argparse.Namespace) -> int:
    from .studies import contact_study

    rows = contact_study(args.catenary, args.pantograph, args.speed, model=args.model)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    headers = ["contact", "k (N/m)", "Fm", "sigma", "max", "min", "uplift (mm)", "loss (%)", "raw max", "d sigma", "max |dF|"]
    table = []
    for r in rows:
        penalty = r["contact"] == "penalty"
        table.append(
            [r["contact"], f"{r['contact_stiffness_n_per_m']:.0e}" if penalty else "inf"]
            + [f"{r[k]:.2f}" for k in ("fm", "sigma", "max", "min", "uplift_support_mm", "loss_pct")]
            + [f"{r['raw_max_n']:.0f}"]
            + ([f"{r['sigma_change']:+.2f}", f"{r['max_force_difference_n']:.2f}"] if penalty else ["", ""])
        )
    first = rows[0]
    print(
        f"{first['catenary']} / {first['pantograph']} at {first['speed_kmh']:g} km/h, {first['model']} model, Newmark damping "
        f"{first['numerical_damping']:g} and a {first['dt_s'] * 1e3:g} ms step in every run; forces in N, 20 Hz-filtered but the raw "
        "maximum (d sigma, max |dF|: from the constraint's)"
    )
    print(_table(headers, table))
    return 0


def _cmd_static(args: argparse.Namespace) -> int:
    from .catenary import build_catenary_model

    model = build_catenary_model(args.catenary)
    config = model.config
    span = args.span - 1
    if not 0 <= span < config.spans.count:
        raise ConfigError(f"--span {args.span}: the catenary has spans 1..{config.spans.count}")
    x0, x1 = config.support_positions_m[span], config.support_positions_m[span + 1]
    in_span = (model.dropper_x_m > x0) & (model.dropper_x_m < x1)
    x = np.linspace(x0, x1, 49)
    elasticity = model.static_elasticity_mm_per_n(x)
    data = {
        "catenary": config.name,
        "span": args.span,
        "dropper_position_in_span_m": (model.dropper_x_m[in_span] - x0).tolist(),
        "dropper_length_m": model.dropper_length_m[in_span].tolist(),
        "dropper_tension_n": model.dropper_tension_n[in_span].tolist(),
        "elasticity_position_in_span_m": (x - x0).tolist(),
        "elasticity_mm_per_n": elasticity.tolist(),
        "contact_wire_height_mm": (1e3 * model.contact_wire_height_m(x)).tolist(),
        "mean_stiffness_n_per_m": float(1e3 / np.mean(elasticity)),
        "uniformity": float((elasticity.max() - elasticity.min()) / (elasticity.max() + elasticity.min())),
    }
    if args.json:
        print(json.dumps(data, indent=2))
        return 0
    print(f"{config.name}: static state of span {args.span} ({x0:g}-{x1:g} m)")
    rows = [
        [f"{p:.2f}", f"{length:.3f}", f"{t:.1f}"]
        for p, length, t in zip(data["dropper_position_in_span_m"], data["dropper_length_m"], data["dropper_tension_n"])
    ]
    print(_table(["dropper at (m)", "length (m)", "static tension (N)"], rows))
    rows = [
        [f"{p:.2f}", f"{e:.3f}", f"{h:.1f}"]
        for p, e, h in zip(data["elasticity_position_in_span_m"][::4], elasticity[::4], data["contact_wire_height_mm"][::4])
    ]
    print()
    print(_table(["x in span (m)", "elasticity (mm/N)", "static height (mm)"], rows))
    print(
        f"\nmean stiffness {data['mean_stiffness_n_per_m']:.0f} N/m, uniformity (e_max - e_min)/(e_max + e_min) "
        f"{100 * data['uniformity']:.1f} %"
    )
    if args.plot:
        from .plotting import plot_elasticity

        plot_elasticity(x, elasticity, np.array([x0, x1]), f"{config.name}: static elasticity, span {args.span}", args.plot)
        print(f"plot written to {args.plot}")
    return 0


def _cmd_drop_test(args: argparse.Namespace) -> int:
    from .catenary.waves import drop_test, drop_test_summary, fit_wave_speed
    from .plotting import plot_drop_test

    response = drop_test(
        args.catenary, args.position, wire=args.wire, force_n=args.force, mass_kg=args.mass, pulse_hz=args.pulse_hz,
        pulse_width_s=args.pulse_width, duration_s=args.duration, dt_s=args.dt, damping=not args.no_damping,
        record_every=args.record_every, allow_slack=args.allow_slack,
    )  # fmt: skip
    try:
        fit = fit_wave_speed(response, x_range_m=tuple(args.fit_range) if args.fit_range else None)
    except ValueError as exc:  # a run too short for a fit still has its map, spectrum and energies
        fit, fit_error = None, str(exc)
    summary = drop_test_summary(response, fit)
    if fit is None:
        summary["fit_error"] = fit_error
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "drop_test.json").write_text(json.dumps(summary, indent=2))
        plot_drop_test(response, fit, out / "drop_test.png")  # matplotlib: the plot extra, named if missing
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"{summary['catenary']}: {summary['excitation']} at x = {summary['source_x_m']:g} m on the {summary['source_wire']} wire, "
          f"{summary['duration_s']:g} s, damping {'on' if summary['damping'] else 'off'}")  # fmt: skip
    if fit is None:
        print(f"  wave speed: no fit ({fit_error})")
    else:
        print(f"  wave speed ({fit.method}, {len(fit.distance_m)} stations): {fit.speed_m_per_s:.1f} m/s; sqrt(T/rho) "
              f"{summary['string_speed_m_per_s']:.1f} m/s, beam group speed {summary['group_speed_m_per_s']:.1f} m/s")  # fmt: skip
    print(f"  spectral peaks at the source: {', '.join(f'{f:.1f}' for f in summary['spectral_peaks_at_source_hz'])} Hz")
    print(f"  energy balance error {summary['energy_balance_error']:.1e}, work {summary['final_work_j']:.3g} J")
    if summary["lowest_dropper_tension_n"] is not None:
        slack = summary["slack_dropper_x_m"]
        state = f"SLACK at x = {', '.join(f'{x:g}' for x in slack)} m (linear result, flagged)" if slack else "all taut"
        print(f"  lowest dropper tension {summary['lowest_dropper_tension_n']:.1f} N: {state}")
    if args.out:
        print(f"wrote drop_test.json and drop_test.png to {args.out}")
    return 0


# the tags a config's comments give its values (shared/reference/validation-data.md): [S] a standard,
# a seed paper or another paper, [T] third-party, [A] an assumption made here, [C] computed
PROVENANCE_TAGS = ("S", "T", "A", "C")


def _provenance_tags(path: Path) -> dict[str, int]:
    """How many of the config file's comments carry each provenance tag."""
    comments = [line.split("#", 1)[1] for line in path.read_text(errors="replace").splitlines() if "#" in line]
    return {tag: sum(c.count(f"[{tag}]") for c in comments) for tag in PROVENANCE_TAGS}


def _config_listing(kinds: list[str]) -> dict:
    """Every named config of ``kinds`` in the folders searched, in their order: the one a name loads
    first, and the paths of those it shadows; with its description, or the error that stops it loading."""
    from .config import config_dirs, load_actuator, load_catenary, load_disturbances, load_neighbour, load_pantograph, shipped_config_dir

    loaders = {
        "catenary": load_catenary, "pantograph": load_pantograph, "actuator": load_actuator, "disturbances": load_disturbances,
        "neighbour": load_neighbour,
    }  # fmt: skip
    shipped = shipped_config_dir().resolve()
    folders: list[dict] = []
    for folder in config_dirs():
        if any(f["resolved"] == folder.resolve() for f in folders):
            continue  # $PANTOGYM_CONFIG_DIR naming the shipped folder itself
        source = "shipped" if folder.resolve() == shipped else "user"
        folders.append({"dir": str(folder), "source": source, "exists": folder.is_dir(), "resolved": folder.resolve()})
    configs: dict[str, list[dict]] = {}
    for kind in kinds:
        found: dict[str, dict] = {}
        for folder in folders:
            for path in sorted((Path(folder["dir"]) / kind).glob("*.toml")):
                if path.stem in found:
                    found[path.stem]["shadows"].append({"source": folder["source"], "path": str(path)})
                    continue
                entry = {"name": path.stem, "source": folder["source"], "path": str(path), "description": "", "shadows": [],
                         "provenance": _provenance_tags(path)}  # fmt: skip
                try:
                    entry["description"] = " ".join(loaders[kind](path).description.split())
                except ConfigError as exc:
                    entry["error"] = str(exc)
                found[path.stem] = entry
        configs[kind] = sorted(found.values(), key=lambda e: e["name"])
    search_path = [{k: v for k, v in f.items() if k != "resolved"} for f in folders]
    return {"search_path": search_path, "configs": configs}


def _cmd_configs(args: argparse.Namespace) -> int:
    listing = _config_listing(args.kind or list(CONFIG_KINDS))
    if args.json:
        print(json.dumps(listing, indent=2))
        return 0
    print("searched in this order (the first config of a name is the one it loads):")
    for i, folder in enumerate(listing["search_path"], 1):
        where = "$PANTOGYM_CONFIG_DIR" if folder["source"] == "user" else "installed with pantogym"
        print(f"  {i}. {folder['dir']} ({folder['source']}: {where}{'' if folder['exists'] else ', no such folder'})")
    for kind, entries in listing["configs"].items():
        rows = []
        for e in entries:
            source = e["source"] + "".join(f" (shadows {s['source']})" for s in e["shadows"])
            description = f"INVALID: {e['error']}" if "error" in e else e["description"]
            tags = " ".join(f"{t}{n}" for t, n in e["provenance"].items() if n)
            rows.append([e["name"], source, tags, description, e["path"]])
        print(f"\n{kind} configs")
        print(_table(["name", "source", "tags", "description", "path"], rows) if rows else "  (none)")
    print("\ntags: how many values each config's comments mark [S] standard or paper, [T] third-party, [A] assumed here, [C] computed")
    return 0


def _cmd_convergence(args: argparse.Namespace) -> int:
    from .studies import convergence_study

    rows = convergence_study(model=args.model, progress=False if args.json else None)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    table = []
    for r in rows:
        change = "" if "sigma_change_pct" not in r else f"{r['sigma_change_pct']:+.2f} % / {r['uplift_change_mm']:+.2f} mm"
        resolution = f"{r['element_length_m']:g} m" if r["model"] == "exact" else "/".join(f"{c:g}" for c in r["modal_cutoff_hz"]) + " Hz"
        table.append(
            [
                f"{r['catenary']} {r['speed_kmh']:g}",
                r["variant"],
                resolution,
                f"{r['dt_s']:.2e}",
                *(f"{r[k]:.2f}" for k in ("fm", "sigma", "max", "min", "uplift_support_mm")),
                change,
            ]
        )
    headers = ["case (km/h)", "variant", "elements / modes", "dt (s)", "Fm", "sigma", "max", "min", "uplift mm", "d sigma / d uplift"]
    print(f"{args.model} model")
    print(_table(headers, table))
    return 0


def _cmd_agreement(args: argparse.Namespace) -> int:
    from .studies import agreement_study

    rows = agreement_study(progress=False if args.json else None)
    failed = [r for r in rows if not r["passed"]]
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        table = [
            [f"{r['catenary']} {r['speed_kmh']:g}", r["quantity"], f"{r['exact']:.2f}", f"{r['modal']:.2f}", f"{r['difference']:+.2f}",
             f"{r['tolerance']:.2f}", OK if r["passed"] else FAIL]
            for r in rows
        ]  # fmt: skip
        print("modal against exact model, each at its defaults")
        print(_table(["case (km/h)", "quantity", "exact", "modal", "difference", "tolerance", "result"], table))
        print(f"\n{len(rows) - len(failed)} of {len(rows)} statistics within tolerance")
    return 1 if failed else 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from .comparison import authority_markdown, markdown_tables, run_comparison  # python-control only here

    def progress(label: str) -> None:
        print(f"  done: {label}", file=sys.stderr, flush=True)

    from .comparison import CONTROLLERS, shipped_policies

    policies = shipped_policies() if args.policies is None else args.policies
    result = run_comparison(
        controllers=args.controllers or CONTROLLERS, speeds_kmh=args.speeds, catenaries=args.catenaries, actuators=args.actuators,
        n_seeds=args.n_seeds, seeds=args.seeds, dual=not args.no_dual, robustness=not args.no_robustness, workers=args.workers,
        policies=policies, randomized_episodes=args.randomized_episodes, backend=args.backend, address=args.address,
        progress=None if args.json else progress,
    )  # fmt: skip
    rows = result["rows"]
    table = "Control authority (passive runs, design model)\n\n" + authority_markdown(rows) + "\n" + markdown_tables(rows)
    if args.out:
        from .plotting import plot_comparison

        os.makedirs(args.out, exist_ok=True)
        with open(os.path.join(args.out, "comparison.json"), "w") as f:
            json.dump({"rows": rows, "cases": result["cases"]}, f, indent=2)
        with open(os.path.join(args.out, "comparison.md"), "w") as f:
            f.write(table)
        paths = plot_comparison(result, args.out)
        if not args.json:
            names = ", ".join(os.path.basename(p) for p in paths)
            print(f"wrote comparison.json, comparison.md and {names} to {args.out}", file=sys.stderr)
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        print(table)
    return 0


def _cmd_benchmark(args: argparse.Namespace) -> int:
    from .benchmark import leaderboard as boards
    from .benchmark.evaluation import CLASSICAL_METHODS, RL_METHODS
    from .benchmark.runner import run_benchmark, ship_median, train_runs
    from .benchmark.tasks import TASKS, resolve_tasks

    if args.list:
        for task in TASKS.values():
            kwargs = ", ".join(f"{k}={v!r}" for k, v in task.env_kwargs.items())
            print(f"{task.name}: {task.env_id}({kwargs}), pantograph {task.scored} scored, {len(task.evaluation_seeds)} episodes")
            print(f"  {task.summary}")
        return 0
    tasks = [t.name for t in resolve_tasks(args.tasks)]
    methods = args.methods or [*CLASSICAL_METHODS, *RL_METHODS]

    def progress(result: dict) -> None:
        if "methods" in result:
            print(f"  evaluated {', '.join(result['methods'])} on {result['task']} ({result['wall_s']:.0f} s)", file=sys.stderr, flush=True)
        else:
            print(f"  trained {result['method']} on {result['task']}, seed {result['seed']} ({result['training_wall_s']:.0f} s)",
                  file=sys.stderr, flush=True)  # fmt: skip

    if args.train and not args.report_only:
        to_train = [m for m in methods if m in RL_METHODS]
        train_runs(to_train, tasks, args.train_seeds, runs_dir=args.runs_dir, total_timesteps=args.total_timesteps,
                   workers=args.workers, progress=progress, backend=args.backend, address=args.address)  # fmt: skip
    if not args.report_only:
        run_benchmark(methods, tasks, seeds=args.seeds, runs_dir=args.runs_dir, out=args.out, workers=args.workers, progress=progress,
                      backend=args.backend, address=args.address)  # fmt: skip
    stored = boards.load_results(args.out)
    if not stored:
        raise ValueError(f"--out {args.out}: no results under {os.path.join(args.out, 'runs')} to report")
    board = boards.leaderboard(stored)
    table = boards.leaderboard_markdown(board)
    # the methods in the order of their best rank on any task
    ranks: dict[str, int] = {}
    for entry in board["tasks"].values():
        for rank, row in enumerate(entry["rows"]):
            ranks[row["method"]] = min(rank, ranks.get(row["method"], rank))
    names = sorted(ranks, key=lambda m: (ranks[m], m))
    table += ("\n### Probability of improvement\n\nP(an episode of the row's method scores better than one of the column's), "
              "averaged over the tasks both have (Mann-Whitney; intervals in leaderboard.json).\n\n")  # fmt: skip
    table += boards.improvement_markdown(board, names)
    table += "\n### What remains, band by band\n\nRMS of the scored pantograph's contact force per band (N), mean over the episodes.\n"
    for task in board["tasks"]:
        table += f"\n**{task}**\n\n" + boards.bands_markdown(board, task)
    with open(os.path.join(args.out, "leaderboard.json"), "w") as f:
        json.dump(board, f, indent=1)
    with open(os.path.join(args.out, "leaderboard.md"), "w") as f:
        f.write(table)
    if args.ship:
        for task in tasks:
            for method in methods:
                if method in RL_METHODS and method in stored.get(task, {}):
                    print(f"  shipped {ship_median(stored[task][method])}", file=sys.stderr)
    try:
        from .plotting import plot_benchmark

        paths = plot_benchmark(board, args.out)
        print(f"wrote leaderboard.json, leaderboard.md, {', '.join(os.path.basename(p) for p in paths)} to {args.out}", file=sys.stderr)
    except ImportError as exc:
        print(f"no figures: {exc}", file=sys.stderr)
    print(json.dumps(board, indent=1) if args.json else table)
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from .metrics import STATISTIC_KEYS
    from .sweep import SweepError, SweepSpec, parse_grid, parse_random, run_sweep

    grid, random = {}, {}
    for text in args.grid or []:
        name, values = parse_grid(text)
        if name in grid:
            raise SweepError(f"--grid {name}: given twice; give its values once")
        grid[name] = values
    for text in args.random or []:
        name, bounds = parse_random(text)
        if name in random:
            raise SweepError(f"--random {name}: given twice")
        random[name] = bounds
    spec = SweepSpec(
        grid, random, samples=args.samples, sample_seed=args.sample_seed, catenary=args.catenary, pantograph=args.pantograph,
        disturbances=args.disturbances, model=args.model, speed_kmh=args.speed, n_pantographs=args.pantographs, spacing_m=args.spacing,
        seed=args.seed, controller=args.controller, actuator=args.actuator,
    )  # fmt: skip
    if args.heatmap:  # checked before anything runs
        varied = [*spec.grid, *spec.random]
        for name in args.heatmap:
            if name not in varied:
                raise SweepError(f"--heatmap {name}: not a varied parameter of this sweep; it varies {varied}")
        if args.statistic not in STATISTIC_KEYS:
            raise SweepError(f"--statistic {args.statistic}: must be one of {list(STATISTIC_KEYS)}")
    total = len({p.run_id for p in spec.points})
    finished = 0

    def progress(record: dict) -> None:
        nonlocal finished
        finished += 1
        what = "ok" if record["status"] == "ok" else f"error: {record['error']}"
        print(f"  [{finished}] run {record['run_id']} ({record['wall_s']:.1f} s) {what}", file=sys.stderr, flush=True)

    print(f"pantogym sweep: {len(spec.points)} points ({total} distinct runs) into {args.out}, backend {args.backend}", file=sys.stderr)
    result = run_sweep(spec, args.out, backend=args.backend, workers=args.workers, address=args.address, max_retries=args.max_retries,
                       retry_errors=args.retry_errors, progress=None if args.json else progress)  # fmt: skip
    written = [str(f) for f in result.files]
    if args.heatmap:
        from .sweep import plot_heatmap

        x, y = args.heatmap
        name = f"heatmap-{args.statistic}-{x}-{y}.png".replace("/", "_")
        written.append(plot_heatmap(result.rows, x, y, Path(args.out) / name, statistic=args.statistic))
    if args.json:
        print(json.dumps(result.rows, indent=1))
        return 0
    print(f"{total} runs: {result.ran} run now, {result.reused} found done in {Path(args.out) / 'runs.jsonl'}; {result.failed} failed")
    errors = [r for r in result.rows if r["status"] != "ok"]
    for r in errors[:10]:
        print(f"  point {r['index']} (run {r['run_id']}): {r['error']}")
    if len(errors) > 10:
        print(f"  ... and {len(errors) - 10} more (the table's error column)")
    print("wrote " + ", ".join(written))
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.soak:
        return _bench_soak(args)
    if args.realtime:
        return _bench_realtime(args)
    if args.ppo:
        return _bench_ppo(args)
    if args.lockstep:
        return _bench_lockstep(args)
    if args.phases:
        return _bench_phases(args)
    if args.env:
        return _bench_envs(args)
    from .simulator import DEFAULT_DT_S
    from .studies import bench_model

    rows = [bench_model("exact", repeats=args.repeats).summary()]
    if args.exact_dt and args.exact_dt != DEFAULT_DT_S["exact"]:
        rows.append(bench_model("exact", dt_s=args.exact_dt, repeats=args.repeats).summary())
    rows.append(bench_model("modal", repeats=args.repeats).summary())
    ratio = rows[-1]["realtime_factor"]["median"] / rows[0]["realtime_factor"]["median"]
    if args.json:
        print(json.dumps({"runs": rows, "modal_over_exact_realtime_factor": ratio}, indent=2))
        return 0
    table = []
    for r in rows:
        rt, sps, wall = r["realtime_factor"], r["steps_per_s"], r["wall_s"]
        table.append(
            [
                r["model"],
                f"{r['catenary']} {r['speed_kmh']:g}",
                f"{r['dt_s']:.1e}",
                str(r["n_dofs"]),
                str(r["physics_steps"]),
                f"{r['first_call_s']:.2f}",
                f"{wall['min']:.3f} / {wall['median']:.3f} / {wall['max']:.3f}",
                f"{rt['min']:.1f} / {rt['median']:.1f} / {rt['max']:.1f}",
                f"{sps['median']:.0f}",
            ]
        )
    headers = ["model", "case (km/h)", "dt (s)", "DOFs", "steps", "first call (s)", "wall min/med/max (s)", "real-time factor min/med/max",
               "steps/s (median)"]  # fmt: skip
    print(_table(headers, table))
    print(f"\nmodal / exact real-time factor (medians, each at its default time step): {ratio:.1f}")
    print(f"{args.repeats} timed passes each after a warm-up call; one core; every dropper checked; no history recorded.")
    return 0


def _bench_realtime(args: argparse.Namespace) -> int:
    from .studies import bench_realtime

    result = bench_realtime(args.calls)
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    headers = ["path", "p50 (ms)", "p99 (ms)", "p99.9 (ms)", "max (ms)", "> 0.2 ms", "> 0.5 ms", "most slack rounds", "unconverged"]
    table = []
    for name in ("simulator_step", "realtime_step"):
        r = result[name]
        table.append(
            [name.replace("_", " ")]
            + [f"{r[k]:.3f}" for k in ("p50_ms", "p99_ms", "p99.9_ms", "max_ms")]
            + [str(r[k]) for k in ("calls_over_0.2_ms", "calls_over_0.5_ms", "max_slack_iterations", "unconverged_steps")]
        )
    print(
        f"one {result['control_period_s'] * 1e3:g} ms control period ({result['physics_steps_per_call']} physics steps), "
        f"{result['calls']} calls, {result['case']}"
    )
    print(_table(headers, table))
    return 0


def _bench_ppo(args: argparse.Namespace) -> int:
    from .studies import bench_ppo_env_share

    share = bench_ppo_env_share(args.ppo_steps)
    if args.json:
        print(json.dumps(share, indent=2))
        return 0
    print(
        f"PPO ({share['config']} on {share['task']}, {share['n_envs']} copies): {share['steps']} steps in {share['wall_s']:.1f} s "
        f"({share['steps_per_s']:.0f} steps/s), {share['env_s']:.1f} s of it in the env: {share['env_share_pct']:.1f} %"
    )
    return 0


def _bench_lockstep(args: argparse.Namespace) -> int:
    from .studies import bench_lockstep

    rows = bench_lockstep(tuple(args.num_envs) if args.num_envs else (1, 8, 16, 32, 48, 64, 128), repeats=args.repeats)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    headers = [
        "copies", "one after another (us/copy) min/med/max", "lockstep (us/copy) min/med/max", "one after another / lockstep",
        "lockstep's memory traffic alone (us/copy, median)", "its lane operations alone",
    ]  # fmt: skip
    table = [
        [str(r["n_copies"])]
        + ["{min:.2f} / {median:.2f} / {max:.2f}".format(**r[k]) for k in ("one_by_one_us", "lockstep_us")]
        + [f"{r['ratio']:.2f}"]
        + [f"{r[k]['median']:.2f}" if k in r else "-" for k in ("memory_alone_us", "arithmetic_alone_us")]
        for r in rows
    ]
    print("the advancing mode pass of the default case per copy, one core (boundary matvecs and the lockstep's gathers included)")
    print(_table(headers, table))
    return 0


def _bench_phases(args: argparse.Namespace) -> int:
    from .studies import bench_phases

    results = [bench_phases(disturbances=world, repeats=args.repeats) for world in ("nominal", None)]
    if args.json:
        print(json.dumps(results, indent=2))
        return 0
    for r in results:
        step = r["step_us"]
        print(
            f"one modal physics step of {r['case']} ({r['boundary_dofs']} boundary DOFs, {r['modes']} modes): "
            f"{step['min']:.2f} / {step['median']:.2f} / {step['max']:.2f} us (min/median/max), "
            f"{r['slack_rounds_per_step']:.2f} slack rounds and {r['refactorisations_per_step']:.3f} refactorisations a step"
        )
        table = [
            [
                p["phase"],
                "" if p["us_per_call"] is None else "{min:.2f} / {median:.2f} / {max:.2f}".format(**p["us_per_call"]),
                "" if p["calls_per_step"] is None else f"{p['calls_per_step']:.3f}",
                "" if p["us_per_step"] is None else f"{p['us_per_step']:.2f}",
            ]
            for p in r["phases"]
        ]
        print(_table(["phase", "us per call min/med/max", "calls per step", "us per step"], table) + "\n")
    return 0


def _bench_envs(args: argparse.Namespace) -> int:
    from .studies import bench_env, bench_vector_env

    en50318 = {"catenary": "en50318-2002", "pantograph": "en50318-2002", "speed_kmh": 300.0}
    # each case on the realistic world (the v1 default) and on the ideal line, to show what the disturbances cost
    cases = [(env_id, {**kwargs, **world}) for env_id, kwargs in (("pantogym/Pantograph-v1", {}), ("pantogym/Pantograph-v1", en50318),
             ("pantogym/DualPantograph-v1", {})) for world in ({}, {"disturbances": None})]  # fmt: skip
    rows = [bench_env(env_id, episodes=args.repeats, **kwargs) for env_id, kwargs in cases]
    vector_rows = [bench_vector_env("pantogym/Pantograph-v1", n, episodes=args.repeats) for n in args.num_envs or [1, 8, 64]]
    if args.json:
        print(json.dumps({"single": rows, "vector": vector_rows}, indent=2))
        return 0

    def label(r: dict) -> str:
        return r["env_id"] + "".join(f" {k}={v}" for k, v in r["kwargs"].items())

    def rates(r: dict) -> str:
        rate = r["steps_per_s"]
        return f"{rate['min']:.0f} / {rate['median']:.0f} / {rate['max']:.0f}"

    def with_resets(r: dict) -> str:
        rate = r["steps_per_s_with_resets"]
        return f"{rate['min']:.0f} / {rate['median']:.0f} / {rate['max']:.0f}"

    def shares(r: dict) -> str:
        share = r["share_pct"]
        return f"{share['control_step']:.1f} / {share['resets']:.1f} / {share['rest']:.1f}"

    table = [[label(r), str(r["steps_per_episode"]), rates(r), f"{r['reset_ms']['median']:.1f}", with_resets(r)] for r in rows]
    headers = ["single env", "steps per episode", "env steps/s min / median / max", "reset (ms, median)", "with resets min / median / max"]
    print(_table(headers, table))
    print()
    table = [[label(r), str(r["num_envs"]), str(r["threads"]), rates(r), with_resets(r), shares(r)] for r in vector_rows]
    headers = ["native vector env", "copies", "threads", "aggregated env steps/s min / median / max", "with resets min / median / max",
               "% control step / resets / rest"]  # fmt: skip
    print(_table(headers, table))
    print(f"\n{args.repeats} episodes each after a warm-up episode; random actions; one process ({os.cpu_count()} cores here).")
    print("Vector env: the shares of the wall time with the resets (medians); the rest runs on one core, the resets on the threads.")
    return 0


def _bench_soak(args: argparse.Namespace) -> int:
    from .studies import soak_vector_env

    trace = not args.no_trace
    reports = [soak_vector_env("pantogym/Pantograph-v1", n, episodes=args.episodes, trace_python=trace) for n in args.num_envs or [8]]
    if args.json:
        print(json.dumps(reports, indent=2))
        return 0
    for r in reports:
        print(f"native vector env {r['env_id']}, {r['num_envs']} copies ({r['threads']} threads), {r['episodes_per_copy']} episodes "
              f"of {r['steps_per_episode']} steps per copy, next-step autoreset, random actions")  # fmt: skip
        table = [[str(row["episodes"]), str(row["env_steps"]), f"{row['wall_s']:.1f}", f"{row['steps_per_s']:.0f}", f"{row['rss_mb']:.1f}",
                  f"{row['traced_mb']:.3f}"] for row in r["samples"]]  # fmt: skip
        print(_table(["episodes", "env steps", "wall (s)", "env steps/s", "RSS (MB)", "traced (MB)"], table))
        print(
            f"RSS {r['rss_start_mb']:.1f} -> {r['rss_end_mb']:.1f} MB ({r['rss_growth_mb']:+.2f} MB, "
            f"{r['rss_slope_mb_per_100_episodes']:+.3f} MB per 100 episodes fitted, peak {r['rss_peak_mb']:.1f} MB); traced Python "
            f"{r['traced_start_mb']:.3f} -> {r['traced_end_mb']:.3f} MB ({r['traced_growth_mb']:+.3f} MB); "
            f"{r['env_steps']} env steps in {r['duration_s']:.1f} s, {r['steps_per_s']:.0f} env steps/s "
            f"(tracemalloc {'on: about 2.5 times slower' if r['trace_python'] else 'off'})\n"
        )
    return 0


def _add_backend_arguments(parser: argparse.ArgumentParser, workers: str) -> None:
    """--backend and --address, as every command that runs many jobs takes them (pantogym.pool)."""
    parser.add_argument("--backend", choices=["local", "ray"], default="local", help=f"local worker processes (default) or Ray ({workers})")
    parser.add_argument(
        "--address", default=None, help="Ray cluster to join (auto, HOST:6379, ray://HOST:10001); default: start a local one"
    )


def _add_model_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--model",
        choices=["modal", "exact"],
        default="modal",
        help="catenary model: modal (fast, default) or exact (full FE, the reference)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pantogym", description="Pantograph-catenary simulator and environments.")
    parser.add_argument("--version", action="version", version=f"pantogym {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("validate", help="EN 50318:2002 conformity at 250 and 300 km/h (exit 1 if any quantity fails)")
    p.add_argument("--json", action="store_true", help="print the statistics as one JSON object")
    _add_model_argument(p)
    p.set_defaults(func=_cmd_validate)

    p = sub.add_parser("simulate", help="simulate a pass and print the statistics per pantograph")
    p.add_argument("--catenary", default="en50318-2002", help="catenary config name or TOML path")
    p.add_argument("--pantograph", default="en50318-2002", help="pantograph config name or TOML path")
    p.add_argument("--speed", type=float, required=True, help="speed in km/h")
    p.add_argument("--pantographs", type=int, default=1, help="number of pantographs")
    p.add_argument("--spacing", type=float, default=200.0, help="spacing between pantographs in m")
    p.add_argument("--dt", type=float, default=None, help="physics time step in s (default: the validated one)")
    p.add_argument("--allow-supercritical", action="store_true", help="allow a speed at or above the wave speed")
    _add_model_argument(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--plot", metavar="FILE.png", help="plot contact force along the track and support uplift")
    p.add_argument("--disturbances", default=None, help="a disturbance config name or TOML path (e.g. nominal); default: the ideal line")
    p.add_argument("--seed", type=int, default=0, help="seed the disturbances are drawn from (default 0)")
    p.add_argument("--neighbour", default=None, help="a neighbouring track and its train: config name (portal, headspan) or TOML path")
    p.add_argument(
        "--contact", choices=["penalty", "constraint"], default="penalty",
        help="penalty (the pantograph config's contact spring, default) or constraint (the head follows the wire while pressed)",
    )  # fmt: skip
    p.add_argument(
        "--numerical-damping", type=float, default=None,
        help="Newmark damping alpha_N in [0, 0.5] (default: 0 with the penalty contact, 0.1 with the constraint contact)",
    )  # fmt: skip
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("contact", help="the penalty contact at growing stiffness against the constraint contact, its limit")
    p.add_argument("--catenary", default="benchmark-2015", help="catenary config name or TOML path (a contact wire with bending stiffness)")
    p.add_argument("--pantograph", default="benchmark-2015", help="pantograph config name or TOML path")
    p.add_argument("--speed", type=float, default=320.0, help="speed in km/h (default 320)")
    _add_model_argument(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_contact)

    p = sub.add_parser("neighbour", help="what a train on the neighbouring track does to the own contact force, through shared supports")
    _add_model_argument(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_neighbour)

    p = sub.add_parser("realism", help="passive statistics on the ideal line and on lines drawn with disturbances, one at a time too")
    p.add_argument("--disturbances", default="nominal", help="disturbance config name or TOML path (default: nominal)")
    p.add_argument("--seeds", type=int, default=50, help="lines drawn per case, seeds 1000 on (default 50)")
    p.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    p.add_argument("--out", default=None, help="folder for realism.json, realism.md and realism.png")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_realism)

    p = sub.add_parser("static", help="static state of a span: dropper lengths and tensions, elasticity")
    p.add_argument("--catenary", default="en50318-2002", help="catenary config name or TOML path")
    p.add_argument("--span", type=int, default=5, help="span number (1-based)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--plot", metavar="FILE.png", help="plot the elasticity along the span")
    p.set_defaults(func=_cmd_static)

    p = sub.add_parser("drop-test", help="release a mass or apply a force step or pulse on the catenary: waves, wave speed, spectrum")
    p.add_argument("--catenary", default="en50318-2002", help="catenary config name or TOML path")
    p.add_argument("--position", type=float, required=True, help="where the load acts, in m along the section")
    p.add_argument("--wire", choices=("contact", "messenger"), default="contact", help="the wire loaded (default contact)")
    load = p.add_mutually_exclusive_group(required=True)
    load.add_argument("--mass", type=float, help="a mass in kg held on the wire and released at t = 0")
    load.add_argument("--force", type=float, help="a force step in N (upwards positive), or the peak of a pulse with --pulse-hz")
    p.add_argument("--pulse-hz", type=float, default=None, help="with --force: a Gaussian-windowed sine pulse at this frequency")
    p.add_argument("--pulse-width", type=float, default=None, help="the pulse's Gaussian width in s (default one period)")
    p.add_argument("--duration", type=float, default=1.0, help="simulated time in s (default 1)")
    p.add_argument("--dt", type=float, default=2.5e-4, help="time step in s (default 2.5e-4)")
    p.add_argument("--record-every", type=int, default=4, help="record every k-th step (default 4: 1 ms at the default dt)")
    p.add_argument("--no-damping", action="store_true", help="switch the config's Rayleigh damping off")
    p.add_argument("--allow-slack", action="store_true", help="return the linear result flagged when a dropper would go slack")
    p.add_argument("--fit-range", type=float, nargs=2, metavar=("LOW", "HIGH"), help="stations (m) the wave-speed fit uses")
    p.add_argument("--out", default=None, help="folder for drop_test.json and drop_test.png (space-time map, arrivals, spectrum)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=_cmd_drop_test)

    p = sub.add_parser("configs", help="every named config (catenary, pantograph, actuator): description, source, file")
    p.add_argument("--kind", action="append", choices=CONFIG_KINDS, help="only this kind (repeatable; default: every kind)")
    p.add_argument("--json", action="store_true", help="print the search path and the configs as JSON")
    p.set_defaults(func=_cmd_configs)

    p = sub.add_parser("convergence", help="convergence of a model in its numerical parameters on the validation cases")
    p.add_argument("--json", action="store_true", help="print JSON")
    _add_model_argument(p)
    p.set_defaults(func=_cmd_convergence)

    p = sub.add_parser("agreement", help="the modal model against the exact one on the validation cases (exit 1 on a miss)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_agreement)

    p = sub.add_parser("compare", help="classical controllers against passive on the full simulator (training/evaluation seeds)")
    p.add_argument("--controllers", nargs="+", default=None, help="controllers to run (default: all)")
    p.add_argument("--speeds", nargs="+", type=float, default=[250.0, 300.0, 320.0, 350.0], help="speeds in km/h")
    p.add_argument("--catenaries", nargs="+", default=["en50318-2002", "benchmark-2015"], help="catenary configs")
    p.add_argument("--actuators", nargs="+", default=["frame-20ms"], help="actuator configs")
    p.add_argument("--n-seeds", type=int, default=10, help="evaluation seeds per row: the first N of 1000, 1001, ... (default 10)")
    p.add_argument(
        "--seeds",
        nargs="+",
        type=int,
        default=None,
        help="explicit evaluation seeds for every row and the randomised plants (not 0-99, the training seeds)",
    )
    p.add_argument("--no-dual", action="store_true", help="skip the dual-pantograph case")
    p.add_argument("--no-robustness", action="store_true", help="skip the off-design block (variants and randomised plants)")
    p.add_argument(
        "--randomized-episodes",
        type=int,
        default=20,
        help="plants of PantographRandomized-v1 (evaluation seeds 1000, 1001, ...) in the off-design block (without --seeds)",
    )
    p.add_argument(
        "--policies",
        nargs="*",
        default=None,
        help="directories of trained policies (agents/train.py) to add (default: the shipped ones, pantogym/policies/)",
    )
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="processes running the cases (default: one per core)")
    _add_backend_arguments(p, "a task per case; --workers: the CPUs of a local instance")
    p.add_argument("--out", help="directory for comparison.json, comparison.md and the figures")
    p.add_argument("--json", action="store_true", help="print the rows as JSON")
    p.set_defaults(func=_cmd_compare)

    p = sub.add_parser(
        "benchmark", help="the research benchmark: methods on fixed tasks, IQM scores with bootstrap intervals, leaderboards"
    )
    p.add_argument("--list", action="store_true", help="list the tasks and what makes each hard, and stop")
    p.add_argument("--tasks", nargs="+", default=None, help="tasks (default: every task; see --list)")
    p.add_argument(
        "--methods", nargs="+", default=None,
        help="classical controllers by name, RL methods (configs/agents/*.toml names: their runs in --runs-dir, or the shipped "
        "<method>-<task> policy), policy directories, or module:factory (default: every classical and RL method)",
    )  # fmt: skip
    p.add_argument("--seeds", nargs="+", type=int, default=None, help="evaluation seeds instead of each task's own (not 0-99)")
    p.add_argument("--train", action="store_true", help="first train the RL methods over --train-seeds (finished runs are kept)")
    p.add_argument("--train-seeds", nargs="+", type=int, default=[0, 1, 2], help="training seeds with --train (default 0 1 2)")
    p.add_argument("--total-timesteps", type=int, default=None, help="with --train: this budget instead of the tasks' (a short check)")
    p.add_argument("--runs-dir", default="agents/runs/benchmark", help="where training runs are written and found")
    p.add_argument("--out", default="agents/results/benchmark", help="results directory (runs/<task>/<method>.json, leaderboards, figures)")
    p.add_argument("--ship", action="store_true", help="copy each RL method's median run to pantogym/policies/<method>-<task>")
    p.add_argument("--report-only", action="store_true", help="evaluate nothing: rebuild the leaderboards and figures from --out")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="processes (default: one per core)")
    _add_backend_arguments(p, "a task per training run or evaluation; --workers: the CPUs of a local instance")
    p.add_argument("--json", action="store_true", help="print the leaderboard as JSON")
    p.set_defaults(func=_cmd_benchmark)

    p = sub.add_parser("sweep", help="a grid or random sample over run arguments and config fields: a resumable table, heat maps")
    p.add_argument(
        "--grid", action="append", metavar="PATH=VALUES",
        help="a parameter and its values, v1,v2,... or start:stop:step (stop included), e.g. catenary.contact_wire.tension_n=18000,21000 "
        "or speed_kmh=250:350:25; repeat for a product grid",
    )  # fmt: skip
    p.add_argument("--random", action="append", metavar="PATH=LOW:HIGH", help="a parameter drawn uniformly in [low, high] (repeatable)")
    p.add_argument("--samples", type=int, default=0, help="points drawn for --random (each crossed with the grid)")
    p.add_argument("--sample-seed", type=int, default=0, help="seed of the --random draw (default 0)")
    p.add_argument("--catenary", default="en50318-2002", help="catenary config name or TOML path")
    p.add_argument("--pantograph", default="en50318-2002", help="pantograph config name or TOML path")
    p.add_argument("--disturbances", default=None, help="a disturbance config name or TOML path; default: the ideal line")
    p.add_argument("--seed", type=int, default=0, help="seed the disturbances are drawn from where not swept (default 0)")
    p.add_argument("--speed", type=float, default=None, help="speed in km/h where not swept")
    p.add_argument("--pantographs", type=int, default=1, help="number of pantographs where not swept")
    p.add_argument("--spacing", type=float, default=200.0, help="spacing between pantographs in m where not swept")
    p.add_argument(
        "--controller", default=None,
        help="where not swept: passive, a policy (shipped name or directory) or module:factory, each an env episode with --actuator; "
        "default: none, the simulator's passive pantograph without an actuator",
    )  # fmt: skip
    p.add_argument("--actuator", default="frame-20ms", help="actuator config of the runs with a controller (default frame-20ms)")
    _add_model_argument(p)
    p.add_argument("--workers", type=int, default=1, help="local worker processes, or CPUs of the local Ray instance (default 1)")
    _add_backend_arguments(p, "a task per run")
    p.add_argument("--max-retries", type=int, default=3, help="attempts after a worker process died (default 3)")
    p.add_argument("--retry-errors", action="store_true", help="rerun the runs the run log holds as errors")
    p.add_argument("--out", required=True, help="output folder: runs.jsonl (resumed from), sweep.json, sweep.csv, sweep.parquet")
    p.add_argument("--heatmap", nargs=2, metavar=("X", "Y"), help="also plot a statistic over two swept parameters")
    p.add_argument("--statistic", default="sigma", help="the statistic of --heatmap (default sigma)")
    p.add_argument("--json", action="store_true", help="print the rows as JSON")
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("bench", help="speed of every model on the EN 50318 case at 300 km/h")
    p.add_argument("--repeats", type=int, default=5, help="timed passes per row")
    p.add_argument(
        "--exact-dt",
        type=float,
        default=7.0e-4,
        help="also time the exact model at this coarser step (default 7e-4 s: the largest within 2 %% of a fine run)",
    )
    p.add_argument("--env", action="store_true", help="time the Gymnasium environments instead (env steps per second)")
    p.add_argument("--soak", action="store_true", help="soak the native vector env instead: memory growth over many autoreset episodes")
    p.add_argument("--realtime", action="store_true", help="latency of one 5 ms control step instead: Simulator.step, the real-time step")
    p.add_argument("--calls", type=int, default=100_000, help="timed calls per path with --realtime (default 100 000)")
    p.add_argument(
        "--lockstep", action="store_true", help="the mode pass per copy instead: one copy after another against N in lockstep (--num-envs)"
    )
    p.add_argument(
        "--phases", action="store_true", help="where a modal physics step of the default case goes instead: each phase alone, one core"
    )
    p.add_argument("--ppo", action="store_true", help="the share of PPO's training wall time spent in the env instead (rl extra)")
    p.add_argument("--ppo-steps", type=int, default=20_480, help="timed PPO steps with --ppo (default 20 480)")
    p.add_argument("--episodes", type=int, default=50, help="episodes per copy with --soak")
    p.add_argument("--no-trace", action="store_true", help="--soak without tracemalloc: RSS only, at full speed")
    p.add_argument(
        "--num-envs",
        type=int,
        nargs="+",
        default=None,
        help="copies of the native vector env (--env: 1 8 64, --soak: 8), or in lockstep (--lockstep: 1 8 16 32 48 64 128)",
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ConfigError, ValueError) as exc:
        print(f"pantogym {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as exc:
        hint = missing_extra(exc, f"pantogym {args.command}")
        if hint is None:
            raise
        print(f"pantogym {args.command}: error: {hint}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
