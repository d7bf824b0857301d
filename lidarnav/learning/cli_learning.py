"""``lidarnav dataset collect|info|augment`` and ``lidarnav train il`` (light module: heavy imports inside commands).

Examples::

    lidarnav dataset collect --kinds corridor,office,hall --worlds 20 --seed 0 --out out/datasets/il --workers 2
    lidarnav dataset collect --kinds corridor --worlds 2 --seed 0 --out out/datasets/il_small --no-ray
    lidarnav dataset info out/datasets/il
    lidarnav dataset augment out/datasets/il out/datasets/il_aug --mode consistent
    lidarnav train il --config configs/il/compact.yaml
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from lidarnav.errors import LidarnavError

dataset_app = typer.Typer(no_args_is_help=True, help="Imitation-learning demonstrations: collect, inspect, augment.")
train_app = typer.Typer(no_args_is_help=True, help="Train learned controllers.")


def _fail(e: Exception) -> None:
    typer.secho(f"error: {e}", fg="red", err=True)
    raise typer.Exit(2)


def _expert_overrides(config: Path | None, sets: list[str]) -> dict:
    import yaml

    from lidarnav.errors import ConfigError
    from lidarnav.fileio import read_yaml_mapping

    d: dict = {}
    if config is not None:
        d.update(read_yaml_mapping(config, "expert config", "ExpertConfig"))
    for it in sets:
        if "=" not in it:
            raise ConfigError(f"--set expects field=value, got {it!r}")
        k, v = it.split("=", 1)
        d[k] = yaml.safe_load(v)
    return d


@dataset_app.command("collect")
def collect_cmd(
    out: Path = typer.Option(..., "--out", "-o", help="dataset directory (shards + manifest.json)"),
    kinds: str = typer.Option("corridor,office,hall", "--kinds", help="comma-separated world kinds"),
    worlds: int = typer.Option(1, "--worlds", help="worlds per kind"),
    seed: int = typer.Option(0, "--seed", help="collection seed S in [0, 1000): world seeds S*10^6 + i"),
    split: str = typer.Option("train", "--split", help="train | test (test world seeds are >= 10^9)"),
    workers: int = typer.Option(1, "--workers", help="Ray CPUs for a local cluster"),
    ray_address: str | None = typer.Option(None, "--ray-address", help="connect to this Ray cluster"),
    no_ray: bool = typer.Option(False, "--no-ray", help="run tasks in this process, one after another"),
    config: Path | None = typer.Option(None, "--config", help="YAML with ExpertConfig fields"),
    set_: list[str] = typer.Option([], "--set", help="ExpertConfig field=value (repeatable), e.g. max_steps=200"),
    compress: bool = typer.Option(False, "--compress", help="write compressed .npz shards"),
    json_only: bool = typer.Option(False, "--json", help="no progress bar; print only the JSON summary"),
    learner: str | None = typer.Option(
        None, "--learner", help="DAgger: the learner drives (weights path or shipped name), the expert labels"
    ),
    beta: float = typer.Option(0.0, "--beta", help="DAgger: probability a step executes the expert's command"),
) -> None:
    """Record expert tours (A → … → F → A) in generated worlds; resumable: a rerun skips complete shards.
    With ``--learner`` the tours are DAgger tours: the learned controller drives and the expert labels."""
    from lidarnav.learning.collect import collect

    try:
        rep = collect(
            out,
            [k.strip() for k in kinds.split(",") if k.strip()],
            worlds,
            seed,
            split,
            _expert_overrides(config, set_),
            workers,
            not no_ray,
            ray_address,
            compress,
            progress=not json_only,
            dagger=None if learner is None else {"model": learner, "beta": beta},
        )
    except LidarnavError as e:
        _fail(e)
    d = rep.to_dict()
    if not json_only:
        typer.echo(
            f"{out}: {d['written']} shard(s) written, {d['skipped_complete']} already complete, "
            f"{len(d['redone'])} redone; {d['samples_written']} samples in {d['wall_s']} s "
            f"({d['samples_per_s']} samples/s)"
        )
    typer.echo(json.dumps(d))


@dataset_app.command("info")
def info_cmd(
    directory: Path = typer.Argument(..., help="dataset directory"),
    split: str | None = typer.Option(None, "--split"),
    json_only: bool = typer.Option(False, "--json"),
) -> None:
    """Counts per kind and behaviour, command and target statistics, refused shards with reasons."""
    from lidarnav.learning.dataset import describe, open_dataset

    try:
        d = describe(open_dataset(directory, split))
    except LidarnavError as e:
        _fail(e)
    if not json_only:
        typer.echo(f"{d['root']} ({d['kind']}): {d['samples']} samples in {d['shards']} shard(s)")
        for k, n in d["per_kind"].items():
            typer.echo(f"  {k:<10} {n:>8}")
        if "behaviour" in d:
            typer.echo("  behaviours: " + ", ".join(f"{k} {v}" for k, v in d["behaviour"].items()))
        for s in d["skipped"]:
            typer.secho(f"  skipped {s['file']}: {s['reason']}", fg="yellow")
    typer.echo(json.dumps(d))


@dataset_app.command("augment")
def augment_cmd(
    src: Path = typer.Argument(..., help="input dataset directory"),
    dst: Path = typer.Argument(..., help="output dataset directory"),
    mode: str = typer.Option("paper", "--mode", help="paper (labels unchanged) | consistent (labels transformed)"),
    transforms: str = typer.Option("all", "--transforms", help="comma-separated D4 transforms or 'all'"),
    no_merge: bool = typer.Option(False, "--no-merge", help="stage 1 only"),
    split: str | None = typer.Option(None, "--split"),
    json_only: bool = typer.Option(False, "--json"),
) -> None:
    """Paper 000 Table 1: stage 1 affine transforms (x8), stage 2 merging of consecutive segments (x2)."""
    from lidarnav.learning.augment import TRANSFORM_NAMES, augment_dataset

    names = list(TRANSFORM_NAMES) if transforms == "all" else [t.strip() for t in transforms.split(",") if t.strip()]
    try:
        c = augment_dataset(src, dst, mode, names, not no_merge, split, progress=not json_only)
    except LidarnavError as e:
        _fail(e)
    if not json_only:
        typer.echo(f"{'stage':<24} {'before':>10} {'after':>10}")
        typer.echo(f"{'1: affine transforms':<24} {c['recorded']:>10} {c['stage1_affine']:>10}")
        if not no_merge:
            typer.echo(f"{'2: data merging':<24} {c['stage1_affine']:>10} {c['stage2_merging']:>10}")
    typer.echo(json.dumps(c))


@train_app.command("il")
def train_il_cmd(
    config: Path = typer.Option(..., "--config", help="training config YAML"),
    resume: bool = typer.Option(False, "--resume", help="continue from the run folder's last checkpoint"),
) -> None:
    """Train an imitation-learning controller (paper 000 CNN or the Pfeiffer baseline) from a config file."""
    try:
        from lidarnav.learning.train_il import main
    except ModuleNotFoundError as e:
        if (e.name or "") != "lidarnav.learning.train_il":
            raise
        _fail(RuntimeError("lidarnav.learning.train_il is not available in this checkout"))
    try:
        main(config, resume=resume)
    except LidarnavError as e:
        _fail(e)
