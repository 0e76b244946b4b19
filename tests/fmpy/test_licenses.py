"""The packaged FMUs carry the project's licence and the licence of every crate linked into their
binaries: the crate set is computed here with ``cargo tree`` (not the metadata walk that wrote it)
and checked against the registry paths compiled into the linux64 binary."""

import re
import subprocess
import zipfile

import pytest

from fmu_tools import ROOT
import licenses

FMUS = ("arm_nmpc", "two_link_arm")
RULE = "=" * 78


def fmu_files(model_id):
    path = ROOT / "target" / "fmu" / f"{model_id}.fmu"
    assert path.exists(), f"{path} is missing: run scripts/build_fmus.py"
    with zipfile.ZipFile(path) as z:
        return {n: z.read(n) for n in z.namelist()}


def cargo_tree(package):
    """{(name, version): license} of the registry crates linked into `package` on the FMUs'
    targets, from cargo tree's normal edges without proc-macros."""
    cmd = ["cargo", "tree", "-e", "normal,no-proc-macro", "--prefix", "none", "-p", package]
    cmd += ["--format", "{p}|{l}"]
    for t in licenses.TARGETS:
        cmd += ["--target", t]
    out = subprocess.run(cmd, cwd=ROOT, check=True, stdout=subprocess.PIPE, text=True).stdout
    crates = {}
    for line in out.splitlines():
        if not line.strip():
            continue
        spec, lic = line.replace(" (*)", "").split("|")
        if "(/" in spec:  # the workspace's own path crates
            continue
        name, version = spec.split(" v")
        crates[(name, version)] = lic
    return crates


def entries(notice):
    """{(name, version): (license line, [(file name, text)])} parsed from the notice."""
    out = {}
    for block in notice.split(RULE)[1:]:
        lines = block.strip("\n").split("\n")
        name, version = lines[0].split(" ")
        lic = lines[1].removeprefix("License: ")
        files = re.findall(r"^--- (.+?) ---\n\n(.*?)(?=\n\n--- |\Z)", "\n".join(lines[2:]), re.S | re.M)
        out[(name, version)] = (lic, files)
    return out


@pytest.mark.parametrize("model_id", FMUS)
def test_fmu_carries_the_project_licence(model_id):
    files = fmu_files(model_id)
    for name in licenses.PROJECT_FILES:
        assert files[f"documentation/licenses/{name}"] == (ROOT / name).read_bytes()
    statement = files["documentation/licenses/LICENSE"].decode()
    assert "MIT OR Apache-2.0" in statement and "The arm_nmpc developers" in statement
    assert 'license = "MIT OR Apache-2.0"' in (ROOT / "Cargo.toml").read_text()
    assert "Apache License\n                        Version 2.0, January 2004" in (
        files["documentation/licenses/LICENSE-APACHE"].decode()
    )
    assert "Permission is hereby granted" in files["documentation/licenses/LICENSE-MIT"].decode()
    index = files["documentation/index.html"].decode()
    for name in ("LICENSE", "LICENSE-MIT", "LICENSE-APACHE", "THIRD_PARTY_LICENSES.txt"):
        assert f'href="licenses/{name}"' in index, name


@pytest.mark.parametrize("model_id", FMUS)
def test_every_linked_crate_has_an_entry_with_its_licence_text(model_id):
    notice = fmu_files(model_id)[licenses.NOTICE].decode()
    found = entries(notice)
    linked = cargo_tree(model_id)
    assert linked, "cargo tree found no crates"
    assert set(found) == set(linked)
    for key, lic in linked.items():
        declared, files = found[key]
        assert declared == lic, key
        assert files, f"{key}: no licence text"
        # A full licence text, not only a statement like typenum's LICENSE "MIT OR Apache-2.0".
        assert max(len(text) for _, text in files) > 500, f"{key}: {files}"


def test_clarabel_apache_text_is_in_the_controller():
    found = entries(fmu_files("arm_nmpc")[licenses.NOTICE].decode())
    [(key, (lic, files))] = [(k, v) for k, v in found.items() if k[0] == "clarabel"]
    assert lic == "Apache-2.0"
    text = "\n".join(t for _, t in files)
    assert "Apache License" in text and "Version 2.0, January 2004" in text
    assert "TERMS AND CONDITIONS FOR USE, REPRODUCTION, AND DISTRIBUTION" in text


def test_crates_compiled_into_the_controller_binary_are_all_listed():
    """The controller's code panics with source locations, which keep each crate's registry path
    also in a stripped binary (the plant's crates leave none to check)."""
    files = fmu_files("arm_nmpc")
    binary = files["binaries/linux64/arm_nmpc.so"]
    seen = set(re.findall(rb"registry/src/[^/\x00]+/([A-Za-z0-9_-]+)-(\d+\.\d+\.\d+)/", binary))
    seen = {(n.decode(), v.decode()) for n, v in seen}
    assert {("clarabel", "0.11.1"), ("nalgebra", "0.35.0")} <= seen
    assert seen <= set(entries(files[licenses.NOTICE].decode()))


def test_a_crate_without_licence_files_gets_the_standard_text_or_stops_the_build(tmp_path, monkeypatch):
    crate = tmp_path / "bare-1.0.0"
    crate.mkdir()
    (crate / "Cargo.toml").write_text("[package]\n")
    c = licenses.Crate("bare", "1.0.0", "MIT OR Zlib", "", crate)
    texts = tmp_path / "texts"
    texts.mkdir()
    monkeypatch.setattr(licenses, "STANDARD_TEXTS", texts)
    with pytest.raises(SystemExit, match="bare 1.0.0 ships no licence file.*MIT"):
        c.texts()
    (texts / "MIT.txt").write_text("mit text")
    with pytest.raises(SystemExit, match="standard text of Zlib"):
        c.texts()
    (texts / "Zlib.txt").write_text("zlib text")
    assert [t for _, t in c.texts()] == ["mit text", "zlib text"]
    (crate / "COPYING").write_text("own text")
    assert c.texts() == [("COPYING", "own text")]
