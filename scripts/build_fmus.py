"""Build the FMUs of this project and package them as FMI 2.0 Co-Simulation archives.

For every model description ``modelDescription/<id>.xml`` (``<id>`` == modelIdentifier == the cargo
library name), build the cdylib in release and write ``target/fmu/<id>.fmu`` holding
``modelDescription.xml``, ``binaries/linux64/<id>.so`` and ``documentation/index.html``.
"""

import argparse
import html
import json
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from generation_date import stamp
from licenses import write_licenses

ROOT = Path(__file__).resolve().parent.parent
MODEL_DESCRIPTIONS = ROOT / "modelDescription"
FMU_DIR = ROOT / "target" / "fmu"


def model_ids():
    """The model identifiers that have a model description, sorted."""
    return sorted(p.stem for p in MODEL_DESCRIPTIONS.glob("*.xml"))


def cargo_build(ids):
    """Build the cdylibs in release; return {id: path of lib<id>.so}."""
    cmd = ["cargo", "build", "--release", "--message-format=json-render-diagnostics"]
    for i in ids:
        cmd += ["-p", i]
    proc = subprocess.run(cmd, cwd=ROOT, stdout=subprocess.PIPE, text=True)
    if proc.returncode != 0:
        sys.exit(f"cargo build failed (exit {proc.returncode})")
    libs = {}
    for line in proc.stdout.splitlines():
        msg = json.loads(line)
        if msg.get("reason") != "compiler-artifact" or "cdylib" not in msg["target"]["kind"]:
            continue
        name = msg["target"]["name"]
        for f in msg["filenames"]:
            if f.endswith(".so"):
                libs[name] = Path(f)
    missing = [i for i in ids if i not in libs]
    if missing:
        sys.exit(f"cargo produced no cdylib for {', '.join(missing)}")
    return libs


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


def package(model_id, lib):
    """Write target/fmu/<id>.fmu and return its path."""
    xml_path = MODEL_DESCRIPTIONS / f"{model_id}.xml"
    xml_text = xml_path.read_text()
    root = ET.fromstring(xml_text)
    ident = root.find("CoSimulation").get("modelIdentifier")
    if ident != model_id:
        sys.exit(f"{xml_path}: modelIdentifier {ident!r} != file stem {model_id!r}")
    FMU_DIR.mkdir(parents=True, exist_ok=True)
    out = FMU_DIR / f"{model_id}.fmu"
    tmp = out.with_suffix(".fmu.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", stamp(xml_text))
        z.write(lib, f"binaries/linux64/{model_id}.so")
        z.writestr("documentation/index.html", documentation(model_id, xml_text))
        write_licenses(z, model_id)
    os.replace(tmp, out)
    return out


def build(ids=None):
    """Build and package the given model identifiers (default: all); return the .fmu paths."""
    ids = ids or model_ids()
    libs = cargo_build(ids)
    return [package(i, libs[i]) for i in ids]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("ids", nargs="*", help=f"model identifiers (default: {' '.join(model_ids())})")
    args = parser.parse_args()
    for path in build(args.ids):
        print(f"built {path.relative_to(ROOT)}")
    import ssp  # scripts/ssp.py: the SSP of the coupled loop, from the packaged FMUs

    print(f"built {ssp.write_ssp().relative_to(ROOT)}")


if __name__ == "__main__":
    main()
