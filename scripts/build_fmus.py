"""Build the FMUs of this project and package them as FMI 2.0 Co-Simulation archives.

For every model description ``modelDescription/<id>.xml`` (``<id>`` == modelIdentifier == the cargo
library name), build the cdylib in release for every platform and write ``target/fmu/<id>.fmu``
holding ``modelDescription.xml`` (stamped with its generation date), ``binaries/<platform>/<id>.<so|dll|dylib>``
(stripped), ``documentation/index.html`` and ``documentation/licenses/`` (``scripts/licenses.py``);
then the SSP of the coupled loop, ``target/fmu/arm_nmpc_loop.ssp`` (``scripts/ssp.py``). Every binary is cross-built on Linux with the tools that
``scripts/toolchains.sh`` installs (this script runs it):

- ``linux64``: x86_64 ELF linked by zig against glibc 2.17 (the manylinux2014 floor),
- ``win64``: x86_64 DLL linked by Debian's mingw-w64,
- ``darwin64``: universal Mach-O (x86_64 and arm64 slices) linked by zig.

``--host-only`` packages only ``linux64``, from the host's own ``cargo build --release`` (the build
``cargo test`` shares), for quick iteration.
"""

import argparse
import glob
import html
import json
import os
import shutil
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path

from generation_date import stamp
from licenses import files as license_files

ROOT = Path(__file__).resolve().parent.parent
MODEL_DESCRIPTIONS = ROOT / "modelDescription"
FMU_DIR = ROOT / "target" / "fmu"
VENV_BIN = ROOT / ".venv" / "bin"


@dataclass(frozen=True)
class Target:
    """One Rust target of a platform's binary (a universal Mach-O has one per slice)."""

    triple: str
    # cargo-zigbuild's spelling of the target (with a glibc version); empty: cargo's own linker.
    zig: str = ""
    # Extra environment of its build, as (name, value) pairs.
    env: tuple = ()


@dataclass(frozen=True)
class Platform:
    """One FMI 2.0 platform folder and how its binary is built."""

    folder: str
    extension: str
    # Empty: the host's plain `cargo build --release`.
    targets: tuple = ()
    lib_prefix: str = "lib"


HOST = Platform("linux64", "so")
PLATFORMS = (
    Platform(
        "linux64",
        "so",
        (Target("x86_64-unknown-linux-gnu", zig="x86_64-unknown-linux-gnu.2.17"),),
    ),
    Platform("win64", "dll", (Target("x86_64-pc-windows-gnu"),), lib_prefix=""),
    # Rust's oldest supported macOS per architecture.
    Platform(
        "darwin64",
        "dylib",
        (
            Target(
                "x86_64-apple-darwin",
                zig="x86_64-apple-darwin",
                env=(("MACOSX_DEPLOYMENT_TARGET", "10.12"),),
            ),
            Target(
                "aarch64-apple-darwin",
                zig="aarch64-apple-darwin",
                env=(("MACOSX_DEPLOYMENT_TARGET", "11.0"),),
            ),
        ),
    ),
)
GLIBC_FLOOR = (2, 17)


def model_ids():
    """The model identifiers that have a model description, sorted."""
    return sorted(p.stem for p in MODEL_DESCRIPTIONS.glob("*.xml"))


def toolchains(host_only=False, wine=False):
    """Install (idempotently) the compilers and tools the builds and the platform tests need."""
    cmd = ["bash", str(ROOT / "scripts" / "toolchains.sh")]
    cmd += ["--host-only"] if host_only else []
    cmd += ["--with-wine"] if wine else []
    if subprocess.run(cmd, cwd=ROOT).returncode != 0:
        sys.exit("scripts/toolchains.sh failed")


def llvm_tool(name):
    """Path of an LLVM tool (`llvm-strip`, `llvm-lipo`, ...): on PATH, else Debian's newest llvm-N."""
    found = shutil.which(name)
    if found:
        return found
    candidates = sorted(
        glob.glob(f"/usr/lib/llvm-*/bin/{name}"),
        key=lambda p: int(Path(p).parts[3].split("-")[1]),
    )
    if not candidates:
        sys.exit(f"{name} not found: run scripts/toolchains.sh")
    return candidates[-1]


def cross_env():
    """Environment of the cross builds: zig and cargo-zigbuild from .venv, and no debug info (the
    packaged copy is stripped; target/release keeps the profile's for profiling)."""
    env = dict(os.environ)
    env["PATH"] = f"{VENV_BIN}{os.pathsep}{env.get('PATH', '')}"
    env["CARGO_PROFILE_RELEASE_DEBUG"] = "0"
    return env


def target_dir():
    """Cargo's target directory (CARGO_TARGET_DIR or the workspace's)."""
    out = subprocess.run(
        ["cargo", "metadata", "--format-version", "1", "--no-deps"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        text=True,
        check=True,
    ).stdout
    return Path(json.loads(out)["target_directory"])


def cargo_build(platform, packages, bins=()):
    """Build `packages` (their libraries, and the binaries `bins`) in release for `platform`; return
    {Rust target (None for the host): its release folder}."""
    base = target_dir()
    builds = [(t, t.zig or t.triple) for t in platform.targets] or [(None, None)]
    folders = {}
    for target, spelling in builds:
        cmd = ["cargo", "zigbuild" if target and target.zig else "build", "--release"]
        env = None
        if target:
            cmd += ["--target", spelling]
            env = cross_env() | dict(target.env)
        for p in packages:
            cmd += ["-p", p]
        cmd += ["--lib"] + [a for b in bins for a in ("--bin", b)]
        print(f"== {platform.folder}: {' '.join(cmd[1:])}", flush=True)
        if subprocess.run(cmd, cwd=ROOT, env=env).returncode != 0:
            sys.exit(f"cargo build for {platform.folder} failed")
        folders[target.triple if target else None] = (
            base / target.triple / "release" if target else base / "release"
        )
    return folders


def strip(src, dst, extension, model_id):
    """Copy the binary `src` to `dst` without symbols or debug info. A Mach-O keeps its global
    symbols (the exports), as Apple's `strip -x` does for a dylib, and is named
    `@rpath/<id>.dylib` rather than by its build path (both tools re-sign the arm64 slice)."""
    flags = ["-x"] if extension == "dylib" else ["--strip-all"]
    subprocess.run([llvm_tool("llvm-strip"), *flags, "-o", str(dst), str(src)], check=True)
    if extension == "dylib":
        install_name = f"@rpath/{model_id}.dylib"
        subprocess.run([llvm_tool("llvm-install-name-tool"), "-id", install_name, str(dst)], check=True)


def platform_binaries(platform, ids, stage):
    """Build `ids` for `platform`; return {id: path of its stripped binary} under the folder `stage`."""
    built = cargo_build(platform, ids)
    out = Path(stage) / platform.folder
    out.mkdir()
    result = {}
    for i in ids:
        name = f"{platform.lib_prefix}{i}.{platform.extension}"
        slices = []
        for target, folder in built.items():
            src = folder / name
            if not src.is_file():
                sys.exit(f"cargo produced no {src}")
            dst = out / f"{target or 'host'}-{i}.{platform.extension}"
            strip(src, dst, platform.extension, i)
            slices.append(dst)
        if len(slices) == 1:
            result[i] = slices[0]
        else:
            # A universal binary: one slice per architecture.
            fat = out / f"{i}.{platform.extension}"
            lipo = [llvm_tool("llvm-lipo"), "-create", "-output", str(fat), *map(str, slices)]
            subprocess.run(lipo, check=True)
            result[i] = fat
    return result


def documentation(model_id, xml_text):
    """documentation/index.html: the model's own page plus a table of every variable."""
    root = ET.fromstring(xml_text)
    rows = []
    for sv in root.iter("ScalarVariable"):
        kind = next(iter(sv))
        rows.append(
            "<tr>"
            + "".join(
                f"<td>{html.escape(v)}</td>"
                for v in (
                    sv.get("name"),
                    sv.get("valueReference"),
                    kind.tag,
                    sv.get("causality", "local"),
                    sv.get("variability", "continuous"),
                    kind.get("start", ""),
                    kind.get("unit", ""),
                    sv.get("description", ""),
                )
            )
            + "</tr>"
        )
    page = MODEL_DESCRIPTIONS / f"{model_id}.html"
    body = page.read_text() if page.exists() else f"<h1>{html.escape(model_id)}</h1>"
    table = (
        "<h2>Variables</h2>\n<table border='1' cellspacing='0' cellpadding='3'>\n"
        "<tr><th>name</th><th>vr</th><th>type</th><th>causality</th><th>variability</th>"
        "<th>start</th><th>unit</th><th>description</th></tr>\n" + "\n".join(rows) + "\n</table>\n"
    )
    return (
        "<!DOCTYPE html>\n<html><head><meta charset='utf-8'>"
        f"<title>{html.escape(model_id)}</title></head><body>\n{body}\n{table}</body></html>\n"
    )


def archive_entries(model_id, xml_text, binaries):
    """{name in the archive: bytes, or the path of a file} of the FMU `model_id`."""
    entries = {"modelDescription.xml": stamp(xml_text).encode()}
    for platform, lib in binaries.items():
        entries[f"binaries/{platform.folder}/{model_id}.{platform.extension}"] = Path(lib)
    entries["documentation/index.html"] = documentation(model_id, xml_text).encode()
    entries.update({name: text.encode() for name, text in license_files(model_id).items()})
    return entries


def package(model_id, binaries):
    """Write target/fmu/<id>.fmu with `binaries` ({platform: path}) and return its path."""
    xml_path = MODEL_DESCRIPTIONS / f"{model_id}.xml"
    xml_text = xml_path.read_text()
    root = ET.fromstring(xml_text)
    ident = root.find("CoSimulation").get("modelIdentifier")
    if ident != model_id:
        sys.exit(f"{xml_path}: modelIdentifier {ident!r} != file stem {model_id!r}")
    entries = archive_entries(model_id, xml_text, binaries)
    FMU_DIR.mkdir(parents=True, exist_ok=True)
    out = FMU_DIR / f"{model_id}.fmu"
    tmp = out.with_suffix(".fmu.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        for name, content in entries.items():
            if isinstance(content, Path):
                z.write(content, name)
            else:
                z.writestr(name, content)
    os.replace(tmp, out)
    return out


def build(ids=None, host_only=False):
    """Build and package the given model identifiers (default: all) for every platform (only the
    host's linux64 with `host_only`); return the .fmu paths."""
    ids = ids or model_ids()
    toolchains(host_only=host_only)
    platforms = (HOST,) if host_only else PLATFORMS
    with tempfile.TemporaryDirectory(prefix="build_fmus_") as stage:
        libs = {p: platform_binaries(p, ids, stage) for p in platforms}
        return [package(i, {p: libs[p][i] for p in platforms}) for i in ids]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("ids", nargs="*", help=f"model identifiers (default: {' '.join(model_ids())})")
    parser.add_argument(
        "--host-only",
        action="store_true",
        help="package only linux64 from the host's `cargo build --release` (quick iteration)",
    )
    args = parser.parse_args()
    for path in build(args.ids, host_only=args.host_only):
        print(f"built {path.relative_to(ROOT)}")
    import ssp  # scripts/ssp.py: the SSP of the coupled loop, from the packaged FMUs

    print(f"built {ssp.write_ssp().relative_to(ROOT)}")


if __name__ == "__main__":
    main()
