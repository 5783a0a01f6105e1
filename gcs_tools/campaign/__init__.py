"""`quadsitl campaign`: many in-process flights of one SPEC on Dask, their metrics in Parquet.

    quadsitl campaign SPEC.toml --out DIR [--workers N | --scheduler tcp://HOST:PORT] [--limit K]
    quadsitl campaign replay DIR --sample K [--replay-out FILE]

spec (the SPEC and its samples), flight (one sample on a worker), store (DIR, Parquet parts,
resume), runner (Dask), report (summary and figures). Rerunning the same command on the same
DIR resumes: the samples stored are skipped, the others flown, none twice.
"""

from __future__ import annotations

from pathlib import Path

from gcs_tools.campaign.spec import Spec, SpecError, load_spec, loads_spec, sample, variant_text

__all__ = ["Spec", "SpecError", "cmd_campaign", "load_spec", "loads_spec", "replay_sample", "report_campaign"]


def cmd_campaign(args) -> int:
    if args.spec == "replay":
        return _cmd_replay(args)
    if args.dir is not None:
        raise SpecError(f"unexpected argument {args.dir!r} (only `campaign replay DIR` takes a directory)")
    if not args.out:
        raise SpecError("--out DIR is required: the campaign's Parquet rows, summary and figures go there")
    from gcs_tools.campaign.runner import run_campaign

    spec = load_spec(args.spec)
    where = f"the scheduler at {args.scheduler}" if args.scheduler else f"a LocalCluster of {args.workers or 2} workers"
    print(f"campaign {spec.name}: {spec.n_samples} samples ({spec.n_grid} grid points x {spec.draws} draws x "
          f"{len(spec.controllers)} controllers) of {Path(spec.scenario_source).name}, on {where}", flush=True)
    counts = run_campaign(spec, args.out, workers=args.workers, scheduler=args.scheduler, limit=args.limit,
                          progress=not args.no_progress)
    if counts["submitted"]:
        rate = counts["flown"] / counts["wall_s"] if counts["wall_s"] > 0 else 0.0
        print(f"campaign: flew {counts['flown']} samples in {counts['wall_s']:.1f} s on {counts['workers']} "
              f"workers ({rate:.2f} runs/s); {counts['already_done']} were done before"
              + (f"; {counts['lost_tasks']} tasks lost by Dask" if counts["lost_tasks"] else ""))
    else:
        print(f"campaign: all {counts['n_samples']} samples were done before; nothing to fly")
    summary = report_campaign(spec, Path(args.out), plots=not args.no_plots)
    done = summary["n_rows"]
    return 0 if done == spec.n_samples or args.limit else 1


def report_campaign(spec: Spec, out: Path, *, plots: bool = True) -> dict:
    from gcs_tools.campaign.report import format_summary, plot_campaign, summarise, write_summary
    from gcs_tools.campaign.store import RunStore

    table = RunStore(out, spec).table()
    rows = table.to_pylist() if table is not None else []
    summary = summarise(rows, spec)
    print(format_summary(summary, spec))
    written = [write_summary(out, summary)]
    if plots and rows:
        written += plot_campaign(rows, spec, out)
    print(f"campaign: wrote {out}/runs/ (Parquet), " + ", ".join(p.name for p in written))
    return summary


def _campaign_spec(out: Path) -> Spec:
    """The SPEC of the campaign in ``out``, as it was flown (its stored base scenario)."""
    import json

    try:
        manifest = json.loads((out / "campaign.json").read_text())
        text = (out / "spec.toml").read_text()
        scen = (out / "scenario.toml").read_text()
    except FileNotFoundError as exc:
        raise SpecError(f"{out}: not a campaign directory ({Path(exc.filename).name} missing)") from None
    except (OSError, ValueError) as exc:
        raise SpecError(f"{out}: cannot be read: {exc}") from None
    spec_src = Path(manifest.get("spec_source", out / "spec.toml"))
    spec = loads_spec(text, str(out / "spec.toml"), spec_src.parent,
                      scenario=(scen, manifest.get("scenario_source", str(out / "scenario.toml"))))
    if spec.digest != manifest.get("digest"):
        raise SpecError(f"{out}: the stored SPEC does not give the campaign's digest (its script changed?)")
    return spec


def replay_sample(out: Path, k: int, dest: Path | None = None) -> tuple[Path, Spec]:
    """Write sample ``k``'s scenario file (its controller in [fcu]); returns (path, spec)."""
    spec = _campaign_spec(out)
    text = variant_text(spec, sample(spec, k))
    dest = dest or out / "replay" / f"sample-{k}.toml"
    dest.parent.mkdir(parents=True, exist_ok=True)
    head = (f"# campaign {spec.name}, sample {k}: `quadsitl up --scenario {dest}` flies it in lockstep with\n"
            f"# the trajectory the campaign flew in process (float32 on the wire in both).\n")
    dest.write_text(head + text)
    return dest, spec


def _cmd_replay(args) -> int:
    if args.dir is None:
        raise SpecError("campaign replay DIR --sample K: give the campaign's directory")
    if args.sample is None:
        raise SpecError("campaign replay: --sample K is required")
    dest, spec = replay_sample(Path(args.dir), args.sample, Path(args.replay_out) if args.replay_out else None)
    s = sample(spec, args.sample)
    from gcs_tools.campaign.spec import format_values

    print(f"campaign replay: sample {args.sample} ({s.controller}, {format_values(s.values)}) -> {dest}")
    if spec.steps:
        print(f"fly it: quadsitl up --scenario {dest} --script {spec.script_source} --speed 0")
    else:
        print(f"fly it: quadsitl up --scenario {dest} --out DIR")
    return 0
