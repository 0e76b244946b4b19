"""The licences of an FMU's binary: the project's own and those of every crate linked into it.

The crates are found in Cargo's metadata (``cargo metadata --filter-platform <target>``) for each
target the FMUs ship (linux64, win64, both darwin64 slices), walking the resolve graph from the FMU's
package over normal dependencies that its enabled features activate: dev- and build-dependencies and
proc-macro crates run at build time and are not linked in. Each crate's licence files are read from
its source directory (``manifest_path``'s folder); a crate that ships none gets the standard text of
its SPDX licences from ``scripts/license_texts/<id>.txt``, which must then exist.

Usage: ``python3 scripts/licenses.py <package> [out_dir]`` writes the FMU's ``documentation/licenses/``
files to ``out_dir`` (default: print the notice to stdout).
"""

import functools
import json
import re
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
STANDARD_TEXTS = Path(__file__).resolve().parent / "license_texts"
# The targets of the shipped binaries: binaries/linux64, win64, and darwin64's two slices.
TARGETS = (
    "x86_64-unknown-linux-gnu",
    "x86_64-pc-windows-gnu",
    "x86_64-apple-darwin",
    "aarch64-apple-darwin",
)
PROJECT_FILES = ("LICENSE", "LICENSE-MIT", "LICENSE-APACHE")
LICENSE_FILE = re.compile(r"^(licen[cs]e|copying|notice|unlicense|copyright)", re.IGNORECASE)
NOTICE = "documentation/licenses/THIRD_PARTY_LICENSES.txt"


@dataclass
class Crate:
    name: str
    version: str
    license: str
    repository: str
    directory: Path
    targets: set = field(default_factory=set)
    declared_file: str = ""

    def texts(self):
        """[(file name, text)] of the crate's licence files, or the standard SPDX texts."""
        names = sorted(p.name for p in self.directory.iterdir() if p.is_file() and LICENSE_FILE.match(p.name))
        if self.declared_file and Path(self.declared_file).name not in names:
            names.append(self.declared_file)
        if names:
            return [(n, (self.directory / n).read_text(errors="replace")) for n in names]
        ids = sorted(set(re.findall(r"[A-Za-z0-9.+-]+", self.license.replace("/", " OR "))) - {"OR", "AND", "WITH"})
        texts = []
        for i in ids:
            path = STANDARD_TEXTS / f"{i}.txt"
            if not path.exists():
                raise SystemExit(
                    f"{self.name} {self.version} ships no licence file and {path} is missing: "
                    f"add the standard text of {i} there"
                )
            texts.append((f"{i} (standard text; the crate ships no licence file)", path.read_text()))
        return texts


@functools.lru_cache(maxsize=None)
def metadata(target):
    """Cargo's metadata with the dependencies of `target` (read once per process)."""
    out = subprocess.run(
        ["cargo", "metadata", "--format-version", "1", "--filter-platform", target, "--locked"],
        cwd=ROOT,
        check=True,
        stdout=subprocess.PIPE,
        text=True,
    ).stdout
    return json.loads(out)


def _active(package, features, dep_name):
    """Whether the normal dependency `dep_name` (its name in the resolve graph: the crate name, or
    the rename) of `package` is activated: not optional, or enabled by one of `features`."""
    entries = [
        d
        for d in package["dependencies"]
        if d["kind"] is None and (d.get("rename") or d["name"]).replace("-", "_") == dep_name
    ]
    if any(not d["optional"] for d in entries):
        return True
    for d in entries:
        key = d.get("rename") or d["name"]
        if key in features:
            return True
        for f in features:
            for item in package["features"].get(f, []):
                if item == f"dep:{key}" or item.startswith(f"{key}/"):
                    return True
    return False


def linked_crates(package):
    """{(name, version): Crate} of the registry crates linked into `package`'s binary on any of
    TARGETS (the workspace's own path crates are under the project's licence)."""
    crates = {}
    for target in TARGETS:
        meta = metadata(target)
        packages = {p["id"]: p for p in meta["packages"]}
        nodes = {n["id"]: n for n in meta["resolve"]["nodes"]}
        roots = [p["id"] for p in meta["packages"] if p["name"] == package and p["source"] is None]
        if len(roots) != 1:
            raise SystemExit(f"no workspace package {package!r}")
        seen, todo = set(), roots
        while todo:
            pid = todo.pop()
            if pid in seen:
                continue
            seen.add(pid)
            node, pkg = nodes[pid], packages[pid]
            for dep in node["deps"]:
                if not any(k["kind"] is None for k in dep["dep_kinds"]):
                    continue
                child = packages[dep["pkg"]]
                if any("proc-macro" in t["kind"] for t in child["targets"]):
                    continue
                if _active(pkg, node["features"], dep["name"]):
                    todo.append(dep["pkg"])
        for pid in seen:
            p = packages[pid]
            if p["source"] is None:
                continue
            key = (p["name"], p["version"])
            c = crates.setdefault(
                key,
                Crate(
                    p["name"],
                    p["version"],
                    p.get("license") or "",
                    p.get("repository") or "",
                    Path(p["manifest_path"]).parent,
                    declared_file=p.get("license_file") or "",
                ),
            )
            c.targets.add(target)
    return dict(sorted(crates.items()))


def notice(package, crates):
    """The text of THIRD_PARTY_LICENSES.txt."""
    rule = "=" * 78
    lines = [
        f"Third-party software linked into the binaries of {package}",
        "",
        f"{len(crates)} Rust crates from crates.io, found in Cargo's metadata for the targets",
        "  " + ", ".join(TARGETS),
        "(a crate not linked on every target names its targets). Each entry below gives the",
        "crate's SPDX licence expression, its repository and the licence files it ships.",
        "The Rust standard library (std, core, alloc and the crates they use), linked into every",
        "Rust binary, is MIT OR Apache-2.0 (copyright The Rust Project Developers); the two",
        "texts are in LICENSE-MIT and LICENSE-APACHE beside this file.",
        "",
    ]
    for c in crates.values():
        lines.append(f"  {c.name} {c.version}  ({c.license or 'no licence declared'})")
    for c in crates.values():
        lines += ["", rule, f"{c.name} {c.version}", f"License: {c.license or 'not declared'}"]
        lines.append(f"Repository: {c.repository or 'not declared'}")
        if c.targets != set(TARGETS):
            lines.append("Targets: " + ", ".join(t for t in TARGETS if t in c.targets))
        for name, text in c.texts():
            lines += ["", f"--- {name} ---", "", text.rstrip()]
    return "\n".join(lines) + "\n"


def files(package):
    """{path inside the FMU: text}: the project's licence and the third-party notice."""
    out = {f"documentation/licenses/{n}": (ROOT / n).read_text() for n in PROJECT_FILES}
    out[NOTICE] = notice(package, linked_crates(package))
    return out


def main():
    if len(sys.argv) not in (2, 3):
        sys.exit(__doc__)
    contents = files(sys.argv[1])
    if len(sys.argv) == 2:
        sys.stdout.write(contents[NOTICE])
        return
    out = Path(sys.argv[2])
    for path, text in contents.items():
        dest = out / path
        dest.parent.mkdir(parents=True, exist_ok=True)
        dest.write_text(text)
        print(f"wrote {dest}")


if __name__ == "__main__":
    main()
