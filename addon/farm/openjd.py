"""``--shards N --openjd JOB.yaml``: an Open Job Description template of a sharded bake.

    python3 -m addon.batch SCENE.blend --outputs ao,irradiance --size 4096 --out DIR --shards 100 --openjd JOB.yaml
    openjd check JOB.yaml
    openjd run JOB.yaml --step Merge --run-dependencies        # the whole job on this machine
    deadline bundle submit ...                                  # or AWS Deadline Cloud (docs/farm.md)

The template (``specificationVersion: jobtemplate-2023-09``) has two steps: *Bake*, whose task
parameter ``Shard`` runs 0 to N - 1, each task ``--shard {{Task.Param.Shard}}/N``, and *Merge*,
which depends on it and runs ``merge {{Param.OutputDir}} --blend {{Param.BlendFile}}``.  Job
parameters: ``BlendFile``, ``Outputs`` and ``OutputDir`` (defaults: this command's; OpenJD takes
a path's default relative to the template's folder, so they are written so), and ``Executable``
and ``BatchScript``,
how a worker starts the bake (defaults: this machine's Python and ``addon/batch.py``, or the
Blender binary when written from inside Blender); a farm whose workers keep them elsewhere sets
them at submission.  The other flags of this command are written into both steps' command
lines as given.

Workers on other platforms (Windows among them): every command is a program and its arguments,
with no shell in between, and both paths are PATH parameters, so a worker's path mapping rules
(``openjd run --path-mapping-rules``, Deadline Cloud's storage profiles) give each worker its own
name for the .blend and the output folder; shards name their request by the .blend's name and
content, not its path, so shards baked under different names merge.  Blender workers (``--farm-worker
blender``, the default inside Blender) on Windows are given ``-p Executable=C:\\...\\blender.exe
-p BatchScript=...\\silhouette_bake\\batch.py`` (docs/farm.md).

Writing the template opens the .blend once to check the request; it bakes nothing.  The product
needs no OpenJD package: the template is plain text.
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from ..cli.errors import EXIT_OK, UsageError
from ..cli.run import Run
from .shards import farm_free

SPECIFICATION = "jobtemplate-2023-09"


def _strip(argv: list[str], flags: tuple[str, ...], blend: str | None) -> list[str]:
    """``argv`` without ``flags`` (and their values) and without the SCENE.blend argument."""
    switches = _switches()
    out, i, blend_seen = [], 0, blend is None
    while i < len(argv):
        token = argv[i]
        if token in flags:
            i += 2
            continue
        previous = argv[i - 1] if i else ""
        value_of_previous = previous.startswith("-") and "=" not in previous and previous not in switches
        if any(token.startswith(flag + "=") for flag in flags):
            pass
        elif not blend_seen and token == blend and not value_of_previous:
            blend_seen = True
        else:
            out.append(token)
        i += 1
    return out


def _switches() -> set[str]:
    """Option strings that take no value (their next token is not theirs)."""
    from ..cli.arguments import parser

    return {s for action in parser()._actions if action.nargs == 0 for s in action.option_strings}


def _yaml(value, indent: int = 0) -> str:
    """A small YAML writer for the template (mappings, lists, strings, numbers)."""
    pad = " " * indent
    if isinstance(value, dict):
        lines = []
        for key, item in value.items():
            if isinstance(item, (dict, list)) and item:
                lines.append(f"{pad}{key}:\n{_yaml(item, indent + 2)}")
            else:
                lines.append(f"{pad}{key}: {_scalar(item)}")
        return "\n".join(lines)
    lines = []
    for item in value:
        if isinstance(item, dict):
            body = _yaml(item, indent + 2)
            lines.append(f"{pad}- {body[indent + 2:]}")
        else:
            lines.append(f"{pad}- {_scalar(item)}")
    return "\n".join(lines)


def _scalar(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, (list, dict)):  # empty
        return "[]" if isinstance(value, list) else "{}"
    return json.dumps(str(value))  # a JSON string is a YAML double-quoted scalar


def launcher(worker: str | None = None) -> tuple[str, list[str], str]:
    """(executable, its arguments before ours, the path of batch.py): how a worker starts this
    add-on's bake, as a Blender binary ("blender") or a Python with the bpy module ("python");
    None: as this process runs (inside a real Blender: its binary)."""
    import bpy

    script = str(Path(__file__).resolve().parent.parent / "batch.py")
    in_blender = bool(bpy.app.binary_path)
    if (worker or ("blender" if in_blender else "python")) == "blender":
        executable = bpy.app.binary_path if in_blender else "blender"
        return executable, ["--background", "--python", "{{Param.BatchScript}}", "--"], script
    return (sys.executable if not in_blender else "python3"), ["{{Param.BatchScript}}"], script


def _path_default(path: Path, folder: Path) -> dict:
    """{"default": path relative to folder} where it lies below folder, else {} (on Windows also
    for a path on another drive, which no relative path reaches)."""
    try:
        relative = os.path.relpath(path, folder)
    except ValueError:
        return {}
    return {} if relative == ".." or relative.startswith(".." + os.sep) else {"default": relative}


def template(request, shards: int, bake_arguments: list[str], folder: Path, worker: str | None = None) -> dict:
    """The job template of ``request`` in ``shards`` shards (a dict in OpenJD's terms), to be
    written into ``folder``.  OpenJD takes a PATH parameter's default relative to the template's
    folder and never above it, so a path below ``folder`` gets that default and one elsewhere
    none (it is then given at submission: ``-p BlendFile=...``)."""
    from ..outputs import REGISTRY

    executable, prefix, script = launcher(worker)
    outputs = ",".join(request.settings.outputs)
    parameters = [
        {"name": "BlendFile", "type": "PATH", "objectType": "FILE", "dataFlow": "IN",
         **_path_default(request.blend, folder), "description": "the .blend file to bake"},
        {"name": "Outputs", "type": "STRING", "default": outputs,
         "description": f"what to bake: {', '.join(o.cli_name for o in REGISTRY.values())}, comma-separated"},
        {"name": "OutputDir", "type": "PATH", "objectType": "DIRECTORY", "dataFlow": "OUT",
         **_path_default(request.out_dir, folder),
         "description": "where the files go (the shards in its shards/ folder)"},
        {"name": "Executable", "type": "STRING", "default": executable,
         "description": "the Python with bpy (or the Blender binary) that runs the bake on a worker"},
        {"name": "BatchScript", "type": "STRING", "default": script,
         "description": "the add-on's batch.py on a worker"},
    ]
    bake = [*prefix, "{{Param.BlendFile}}", *bake_arguments, "--outputs", "{{Param.Outputs}}", "--out",
            "{{Param.OutputDir}}", "--shard", f"{{{{Task.Param.Shard}}}}/{shards}"]
    merge = [*prefix, "merge", "{{Param.OutputDir}}", "--blend", "{{Param.BlendFile}}"]
    return {
        "specificationVersion": SPECIFICATION,
        "name": f"Silhouette Bake {request.blend.name} ({shards} shards)",
        "description": f"Bake {outputs} of {', '.join(ob.name for ob in request.objects)} in {shards} shards, "
                       "then merge them (written by addon/farm/openjd.py)",
        "parameterDefinitions": parameters,
        "steps": [
            {"name": "Bake",
             "parameterSpace": {"taskParameterDefinitions": [
                 {"name": "Shard", "type": "INT", "range": f"0-{shards - 1}"}]},
             "script": {"actions": {"onRun": {"command": "{{Param.Executable}}", "args": bake}}}},
            {"name": "Merge",
             "dependencies": [{"dependsOn": "Bake"}],
             "script": {"actions": {"onRun": {"command": "{{Param.Executable}}", "args": merge}}}},
        ],
    }


class JobTemplateRun(Run):
    """Check the request (open the .blend, resolve everything) and write its job template."""

    def execute(self) -> int:
        options = self.options
        if options.shards is None:
            raise UsageError("--openjd needs --shards N, the number of tasks of the Bake step")
        if options.shard is not None:
            raise UsageError("--shard I/N bakes one shard; --openjd writes the job of all of them: give one of them")
        target = Path(options.openjd).expanduser().absolute()
        if target.is_dir():
            raise UsageError(f"--openjd {target} is a folder; give a file name such as job.yaml")
        request = self._resolve()
        bake_arguments = _strip(farm_free(self.argv), ("--outputs", "--out"), options.blend)
        again = self._reparse(bake_arguments)
        if again.outputs is not None or again.out is not None or again.blend is not None:
            raise UsageError("with --openjd write SCENE.blend, --outputs and --out in full (they become the "
                             "job's parameters)")
        job = template(request, options.shards, bake_arguments, target.parent, options.farm_worker)
        text = (f"# Open Job Description template of a sharded Silhouette Bake ({SPECIFICATION}).\n"
                f"# Check it with 'openjd check {target.name}', run it here with 'openjd run {target.name} "
                f"--step Merge --run-dependencies'.\n" + _yaml(job) + "\n")
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            temporary = target.with_name(f".{target.name}.tmp")
            temporary.write_text(text)
            temporary.replace(target)
        except OSError as error:
            raise UsageError(f"--openjd {target}: cannot write it: {error.strerror}") from None
        for parameter in job["parameterDefinitions"]:
            if parameter["type"] == "PATH" and "default" not in parameter:
                self.say(f"{parameter['name']} has no default in {target.name}: it lies outside {target.parent}, and "
                         f"OpenJD takes paths' defaults only below the template's folder; give it when the job is "
                         f"run (openjd run ... -p {parameter['name']}=PATH) or write the template beside it")
        print(f"Wrote {target}: {options.shards} Bake tasks (--shard 0/{options.shards} to "
              f"{options.shards - 1}/{options.shards}) and a Merge into {request.out_dir}", file=self.stdout,
              flush=True)
        return EXIT_OK

    @staticmethod
    def _reparse(arguments: list[str]):
        from ..cli.arguments import parser

        return parser().parse_args(arguments)
