"""Bakes beyond one machine: shards, their merge, and job templates for render farms.

    partition.py   which shade points a shard integrates: runs along the core's Morton curve, cut
                   where the expected cost (the core's per-point work counters on a sample) is even
    manifest.py    a shard's files in DIR/shards/ and the identity of the request they belong to
    shards.py      --shard I/N: bake one part, write it as a shard (no final file)
    merge.py       merge DIR: refuse missing, duplicate, foreign or mismatched shards, else write the
                   files and report.json exactly as one run would
    openjd.py      --shards N --openjd JOB.yaml: an Open Job Description template (Bake and Merge steps)

How to run them on a farm: docs/farm.md.
"""
from __future__ import annotations


def run_for(options, argv: list[str], signals, stdout, stderr):
    """The farm's run for these bake arguments (a shard, a job template), or None for a plain bake."""
    from ..cli.errors import UsageError
    from .shards import check_spelled_out

    if options.shard is None and options.shards is None and options.openjd is None:
        if options.farm_worker is not None:
            raise UsageError("--farm-worker says how a job template's workers start: give it with --openjd JOB.yaml")
        return None
    check_spelled_out(options, argv)
    if options.openjd is not None:
        from .openjd import JobTemplateRun

        return JobTemplateRun(options, argv, signals, stdout, stderr)
    if options.shards is not None:
        raise UsageError("--shards N writes a job template: give --openjd JOB.yaml too (one shard is --shard I/N)")
    from .shards import ShardRun

    return ShardRun(options, argv, signals, stdout, stderr)


def merge_run(argv: list[str], signals, stdout, stderr):
    """The run of ``merge DIR [--keep-shards]`` (``argv`` starts with "merge")."""
    from .merge import MergeRun, merge_parser

    options = merge_parser().parse_args(argv[1:])
    return MergeRun(options, argv, signals, stdout, stderr)
