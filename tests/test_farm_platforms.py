"""The farm across platforms: the OpenJD template on workers that see the files under other names.

- A Windows worker: the template written here passes ``openjd check``; rendered as a Windows
  worker renders it (openjd's own path mapping, in its Windows form, from a submitter's POSIX
  paths to P:\\, with the Windows Blender and the installed extension's batch.py given at
  submission), every command is a program and its arguments with no shell syntax, the paths are
  Windows paths, and the command lines parse with the batch CLI's own parsers.  The rendered
  template is written to out/farm_windows_worker.json for reading.
- Path mapping for real, here: ``openjd run --path-mapping-rules`` maps the submitter's folder to
  the worker's (another name for the same files), and shards baked under different names merge
  into the one-shot bake's files, bit for bit.
"""
from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path, PurePosixPath, PureWindowsPath

import pytest

bpy = pytest.importorskip("bpy")
openjd_model = pytest.importorskip("openjd.model")
openjd_sessions = pytest.importorskip("openjd.sessions")

from addon.cli.arguments import parser  # noqa: E402
from addon.farm.merge import merge_parser  # noqa: E402
from tests.test_batch import read_top_down  # noqa: E402
from tests.test_farm import DIRECT, IMAGE, OPENJD, bake_ok, demo, one_shot_direct  # noqa: E402, F401

ROOT = Path(__file__).resolve().parent.parent
RENDERED = ROOT / "out" / "farm_windows_worker.json"
WINDOWS_BLENDER = r"C:\Program Files\Blender Foundation\Blender 4.2\blender.exe"
WINDOWS_BATCH = (r"C:\Users\render\AppData\Roaming\Blender Foundation\Blender\4.2\extensions\user_default"
                 r"\silhouette_bake\batch.py")
SHELL_SYNTAX = re.compile(r"[|&;<>`]|\$\(|\$\{|&&|\|\|")


def write_template(blend: Path, out: Path, job: Path, shards: int = 2, *worker, arguments=IMAGE) -> dict:
    bake_ok(blend, *arguments, "--out", out, "--shards", str(shards), "--openjd", job, *worker)
    import yaml  # openjd-model's dependency

    return yaml.safe_load(job.read_text())


def render_for_windows(template: dict, values: dict, rules: list[dict]) -> dict:
    """Each step's commands as a Windows worker runs them: its path mapping rules applied to the
    PATH parameters (openjd.sessions' rules, in their Windows form), the rest as given."""
    from openjd.model import ParameterValue, ParameterValueType, SymbolTable, create_job, decode_job_template
    from openjd.sessions import PathFormat, PathMappingRule
    from openjd.sessions import _path_mapping

    job = create_job(job_template=decode_job_template(template=template), job_parameter_values={
        name: ParameterValue(type=ParameterValueType(kind), value=value) for name, (kind, value) in values.items()})
    mapping = [PathMappingRule(source_path_format=PathFormat(rule["source_path_format"]),
                               source_path=PurePosixPath(rule["source_path"]),
                               destination_path=PureWindowsPath(rule["destination_path"])) for rule in rules]
    saved = _path_mapping.os_name
    _path_mapping.os_name = "nt"   # the worker's platform decides the mapped paths' form
    try:
        symbols = {}
        for name, (kind, value) in values.items():
            mapped = value
            if kind == "PATH":
                for rule in mapping:
                    matched, mapped = rule.apply(path=value)
                    if matched:
                        break
            symbols[f"Param.{name}"], symbols[f"RawParam.{name}"] = mapped, value
    finally:
        _path_mapping.os_name = saved
    rendered = {}
    for step in job.steps:
        action = step.script.actions.onRun
        table = SymbolTable(source={**symbols, "Task.Param.Shard": "1"})
        rendered[step.name] = [action.command.resolve(symtab=table), *(a.resolve(symtab=table) for a in action.args)]
    return rendered


@pytest.mark.skipif(not OPENJD.exists(), reason="openjd-cli is not installed (requirements.txt pins it)")
def test_template_checks_and_renders_for_a_windows_worker(demo, tmp_path):  # noqa: F811
    bundle = tmp_path / "bundle"
    bundle.mkdir()
    blend = bundle / "scene.blend"
    shutil.copy(demo, blend)
    job = bundle / "job.yaml"
    template = write_template(blend, bundle / "bake", job, 2, "--farm-worker", "blender")
    check = subprocess.run([str(OPENJD), "check", str(job)], capture_output=True, text=True, timeout=60)
    assert check.returncode == 0 and "passes validation checks" in check.stdout, check.stdout + check.stderr
    kinds = {p["name"]: p["type"] for p in template["parameterDefinitions"]}
    assert kinds["BlendFile"] == "PATH" and kinds["OutputDir"] == "PATH"   # what path mapping applies to

    submitted = "/mnt/projects/shot 010"
    rules = [{"source_path_format": "POSIX", "source_path": submitted, "destination_path": r"P:\projects\shot 010"}]
    values = {"BlendFile": ("PATH", f"{submitted}/scene.blend"), "OutputDir": ("PATH", f"{submitted}/bake"),
              "Outputs": ("STRING", "ao,irradiance"), "Executable": ("STRING", WINDOWS_BLENDER),
              "BatchScript": ("STRING", WINDOWS_BATCH)}
    rendered = render_for_windows(template, values, rules)
    RENDERED.parent.mkdir(exist_ok=True)
    RENDERED.write_text(json.dumps({"path_mapping_rules": {"version": "pathmapping-1.0", "path_mapping_rules": rules},
                                    "parameters": {k: v for k, (_, v) in values.items()}, "commands": rendered},
                                   indent=2) + "\n")

    for step, argv in rendered.items():
        assert argv[0] == WINDOWS_BLENDER, step                     # the program itself, no shell
        assert not [a for a in argv if SHELL_SYNTAX.search(a)], (step, argv)
    bake, merge = rendered["Bake"], rendered["Merge"]
    # Blender's own arguments, then the batch CLI's after "--".
    assert bake[1:5] == ["--background", "--python", WINDOWS_BATCH, "--"]
    options = parser().parse_args(bake[5:])
    assert options.blend == r"P:\projects\shot 010\scene.blend"
    assert options.out == r"P:\projects\shot 010\bake" and tuple(options.shard) == (1, 2)
    assert options.outputs == ("ao", "irradiance")
    assert merge[5] == "merge"
    merging = merge_parser().parse_args(merge[6:])
    assert merging.folder == r"P:\projects\shot 010\bake" and merging.blend == r"P:\projects\shot 010\scene.blend"
    for path in (options.blend, options.out, merging.folder):
        assert PureWindowsPath(path).drive == "P:" and "/" not in path


def exr_files(folder: Path) -> dict:
    return {p.name: read_top_down(p) for p in sorted(folder.glob("*.exr"))}


@pytest.mark.skipif(not OPENJD.exists(), reason="openjd-cli is not installed (requirements.txt pins it)")
def test_workers_that_see_the_files_under_other_names_merge(demo, one_shot_direct, tmp_path):  # noqa: F811
    """The submitter's folder and the worker's are two names of one folder (a link): openjd maps
    one to the other, and a shard baked under each name merges with the other."""
    project = tmp_path / "project"
    project.mkdir()
    shutil.copy(demo, project / "scene.blend")
    worker_view = tmp_path / "worker-mount"
    worker_view.symlink_to(project, target_is_directory=True)
    job = project / "job.yaml"
    write_template(project / "scene.blend", project / "bake", job, shards=2, arguments=DIRECT)
    # Shard 0 on a worker that sees the project as worker-mount/ (openjd's mapping), shard 1 as
    # the submitter saw it, then the merge on the mapped worker.
    rules = json.dumps({"version": "pathmapping-1.0", "path_mapping_rules": [
        {"source_path_format": "POSIX", "source_path": str(project), "destination_path": str(worker_view)}]})
    run = subprocess.run([str(OPENJD), "run", str(job), "--step", "Bake", "--task-param", "Shard=0",
                          "--path-mapping-rules", rules], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-2000:]
    assert str(worker_view / "scene.blend") in run.stdout   # it ran under the worker's name
    bake_ok(project / "scene.blend", *DIRECT, "--out", project / "bake", "--shard", "1/2")
    run = subprocess.run([str(OPENJD), "run", str(job), "--step", "Merge", "--path-mapping-rules", rules],
                         capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-2000:]
    merged = exr_files(project / "bake")
    expected = exr_files(one_shot_direct)
    assert sorted(merged) == sorted(expected) and expected
    for name, (pixels, channels) in expected.items():
        assert merged[name][1] == channels and (merged[name][0] == pixels).all(), name
    report = json.loads((project / "bake" / "report.json").read_text())
    assert report["input"]["blend_file"] == str(worker_view / "scene.blend")
    assert sys.executable  # the template's Executable default: this Python
