"""The packaged FMUs' binaries for every platform, proven on the archives in target/fmu.

- linux64: no glibc symbol version above 2.17 (every other test of the suite loads this binary);
- win64: the project's `cosim` runner, built for Windows, loads the win64 binaries under Wine and runs
  the default scenario to the Linux run's outcome; each DLL exports the 34 functions and imports only
  Windows' own DLLs;
- darwin64 (no macOS here, so LLVM's tools inspect it): a universal binary with x86_64 and arm64
  slices, each exporting the 34 functions, linking nothing outside the OS's /usr/lib, and the arm64
  slice carrying an intact ad-hoc code signature (Apple silicon refuses unsigned code).
"""

import hashlib
import os
import re
import shutil
import struct
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

import build_fmus
import cosim

ROOT = build_fmus.ROOT
IDS = build_fmus.model_ids()
PLATFORMS = {p.folder: p for p in build_fmus.PLATFORMS}
WINE = "/usr/lib/wine/wine64"
WINESERVER = "/usr/lib/wine/wineserver64"
# Windows' own DLLs (msvcrt.dll ships with every Windows since XP; the api-ms-win-* set is an API
# contract of Windows 8 and later).
WINDOWS_DLLS = {
    "kernel32.dll",
    "ntdll.dll",
    "msvcrt.dll",
    "advapi32.dll",
    "userenv.dll",
    "ws2_32.dll",
    "bcryptprimitives.dll",
    "api-ms-win-core-synch-l1-2-0.dll",
}
# Part of every macOS: libSystem, and the two libraries Rust's std links beside it.
MACOS_DYLIBS = {"/usr/lib/libSystem.B.dylib", "/usr/lib/libiconv.2.dylib", "/usr/lib/libresolv.9.dylib"}
LINUX_NEEDED = {
    "libc.so.6",
    "libm.so.6",
    "libpthread.so.0",
    "libdl.so.2",
    "librt.so.1",
    "ld-linux-x86-64.so.2",
    "libgcc_s.so.1",
}


def cs_functions():
    """The 34 FMI 2.0 Co-Simulation functions, from the list the FMU crates export."""
    src = (ROOT / "plant/shared/fmi2_cs/src/ffi.rs").read_text()
    block = src[src.index("macro_rules! with_cs_functions") :]
    names = re.findall(r"=\s*(fmi2\w+)\s*:", block[: block.index("\n}\n")])
    assert len(names) == 34 and len(set(names)) == 34, names
    return names


def run(cmd, **kw):
    """Run `cmd` and return its stdout; a failure shows the command and its stderr."""
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)
    assert proc.returncode == 0, f"{cmd} exited {proc.returncode}:\n{proc.stderr}\n{proc.stdout}"
    return proc.stdout


def llvm(name, *args):
    return run([build_fmus.llvm_tool(name), *map(str, args)])


@pytest.fixture(scope="module")
def unpacked(tmp_path_factory):
    """{(id, platform folder): path of the binary unpacked from target/fmu/<id>.fmu}."""
    build_fmus.toolchains(wine=True)
    out = {}
    for i in IDS:
        fmu = build_fmus.FMU_DIR / f"{i}.fmu"
        assert fmu.is_file(), f"{fmu} is missing: run scripts/build_fmus.py"
        dest = tmp_path_factory.mktemp(i)
        with zipfile.ZipFile(fmu) as z:
            z.extractall(dest)
        for p in PLATFORMS.values():
            out[(i, p.folder)] = dest / "binaries" / p.folder / f"{i}.{p.extension}"
    return out


@pytest.mark.parametrize("model_id", IDS)
def test_the_archive_holds_one_binary_per_platform(model_id):
    with zipfile.ZipFile(build_fmus.FMU_DIR / f"{model_id}.fmu") as z:
        binaries = sorted(n for n in z.namelist() if n.startswith("binaries/"))
    assert binaries == sorted(
        f"binaries/{p.folder}/{model_id}.{p.extension}" for p in PLATFORMS.values()
    )


@pytest.mark.parametrize("platform", sorted(PLATFORMS))
@pytest.mark.parametrize("model_id", IDS)
def test_no_binary_names_the_build_folder(unpacked, model_id, platform):
    assert str(ROOT).encode() not in unpacked[(model_id, platform)].read_bytes()


@pytest.mark.parametrize("model_id", IDS)
def test_linux64_needs_no_glibc_above_2_17(unpacked, model_id):
    so = unpacked[(model_id, "linux64")]
    versions = set(re.findall(r"\bGLIBC_(\d+)\.(\d+)", llvm("llvm-readelf", "--version-info", so)))
    assert versions, "no GLIBC symbol versions found: not a glibc binary?"
    newest = max((int(a), int(b)) for a, b in versions)
    assert newest <= build_fmus.GLIBC_FLOOR, f"{so.name} needs GLIBC_{newest[0]}.{newest[1]}"
    needed = set(re.findall(r"\(NEEDED\)\s+Shared library: \[([^\]]+)\]", llvm("llvm-readelf", "-d", so)))
    assert needed <= LINUX_NEEDED, needed - LINUX_NEEDED


@pytest.mark.parametrize("model_id", IDS)
def test_linux64_exports_the_34_functions_and_is_stripped(unpacked, model_id):
    so = unpacked[(model_id, "linux64")]
    exported = set(llvm("llvm-nm", "-D", "--defined-only", "--format=just-symbols", so).split())
    assert set(cs_functions()) <= exported
    sections = llvm("llvm-readelf", "-S", so)
    assert ".symtab" not in sections and ".debug_info" not in sections


@pytest.mark.parametrize("model_id", IDS)
def test_win64_exports_the_34_functions_and_imports_only_windows_dlls(unpacked, model_id):
    dll = unpacked[(model_id, "win64")]
    dump = llvm("llvm-objdump", "-p", dll)
    assert "file format coff-x86-64" in dump
    table = dump[dump.index("Export Table:") :]
    exported = set(re.findall(r"^\s+\d+\s+0x[0-9a-f]+\s+(\w+)$", table, re.M))
    assert exported == set(cs_functions()), exported ^ set(cs_functions())
    imports = {n.lower() for n in re.findall(r"DLL Name: (\S+)", dump)}
    assert imports and imports <= WINDOWS_DLLS, imports - WINDOWS_DLLS
    headers = llvm("llvm-readobj", "--file-headers", "--sections", dll)
    assert "PointerToSymbolTable: 0x0" in headers and ".debug_info" not in headers


@pytest.mark.parametrize("model_id", IDS)
def test_darwin64_is_universal_with_both_slices(unpacked, model_id):
    dylib = unpacked[(model_id, "darwin64")]
    archs = llvm("llvm-lipo", "-archs", dylib).split()
    assert sorted(archs) == ["arm64", "x86_64"]


@pytest.mark.parametrize("arch", ["x86_64", "arm64"])
@pytest.mark.parametrize("model_id", IDS)
def test_darwin64_slice_exports_the_34_functions_and_links_only_the_os(unpacked, model_id, arch):
    dylib = unpacked[(model_id, "darwin64")]
    exported = set(llvm("llvm-nm", "--arch", arch, "-g", "--defined-only", "--format=just-symbols", dylib).split())
    assert {f"_{n}" for n in cs_functions()} <= exported
    headers = llvm("llvm-objdump", "--macho", "--arch", arch, "--private-headers", dylib)
    filetype_and_flags = headers.splitlines()[3]
    assert re.search(r"\bDYLIB\b.*\bTWOLEVEL\b", filetype_and_flags), filetype_and_flags
    own = re.findall(r"cmd LC_ID_DYLIB\n\s+cmdsize \d+\n\s+name (\S+)", headers)
    assert own == [f"@rpath/{model_id}.dylib"]
    dylibs = set(re.findall(r"cmd LC_LOAD(?:_WEAK)?_DYLIB\n\s+cmdsize \d+\n\s+name (\S+)", headers))
    assert "/usr/lib/libSystem.B.dylib" in dylibs and dylibs <= MACOS_DYLIBS, dylibs - MACOS_DYLIBS
    # Every undefined symbol is looked up in one of those libraries by name (two-level namespace).
    undefined = llvm("llvm-nm", "--arch", arch, "-u", "-m", dylib).splitlines()
    assert undefined
    libraries = {Path(d).name.split(".")[0] for d in dylibs}
    sources = {re.fullmatch(r".*\(undefined\).* \(from (\S+)\)", line)[1] for line in undefined}
    assert sources <= libraries, sources - libraries


def code_signature_check(macho):
    """Verify the ad-hoc code signature of a thin 64-bit Mach-O: every page hash of its
    CodeDirectory matches the file. Returns the CodeDirectory's flags."""
    magic, _cpu, _sub, _ftype, ncmds, _size, _flags, _res = struct.unpack_from("<8I", macho, 0)
    assert magic == 0xFEEDFACF, hex(magic)
    off, sig = 32, None
    for _ in range(ncmds):
        cmd, cmdsize = struct.unpack_from("<2I", macho, off)
        if cmd == 0x1D:  # LC_CODE_SIGNATURE
            sig = struct.unpack_from("<2I", macho, off + 8)
        off += cmdsize
    assert sig is not None, "no LC_CODE_SIGNATURE: macOS on Apple silicon refuses to load it"
    dataoff, _datasize = sig
    smagic, _length, count = struct.unpack_from(">3I", macho, dataoff)
    assert smagic == 0xFADE0CC0, hex(smagic)
    for k in range(count):
        btype, boff = struct.unpack_from(">2I", macho, dataoff + 12 + 8 * k)
        if btype != 0:  # CSSLOT_CODEDIRECTORY
            continue
        cd = dataoff + boff
        cmagic, _len, _ver, flags, hash_off, _ident, _nspecial, ncode, limit = struct.unpack_from(">9I", macho, cd)
        hash_size, hash_type, _platform, page_log2 = struct.unpack_from(">4B", macho, cd + 36)
        assert cmagic == 0xFADE0C02 and hash_type == 2 and hash_size == 32  # SHA-256
        assert limit == dataoff, "the signature does not cover the whole image"
        page = 1 << page_log2
        assert ncode == -(-limit // page)
        for n in range(ncode):
            want = macho[cd + hash_off + 32 * n : cd + hash_off + 32 * (n + 1)]
            got = hashlib.sha256(macho[n * page : min((n + 1) * page, limit)]).digest()
            assert got == want, f"page {n} does not match its hash"
        return flags
    raise AssertionError("no CodeDirectory in the signature")


@pytest.mark.parametrize("model_id", IDS)
def test_darwin64_arm64_slice_has_a_valid_ad_hoc_signature(unpacked, model_id, tmp_path):
    thin = tmp_path / "arm64.dylib"
    llvm("llvm-lipo", unpacked[(model_id, "darwin64")], "-thin", "arm64", "-output", thin)
    image = bytearray(thin.read_bytes())
    flags = code_signature_check(image)
    assert flags & 0x2, "not an ad-hoc signature"  # CS_ADHOC
    # The check itself sees a changed byte of code.
    image[0x1000] ^= 0xFF
    with pytest.raises(AssertionError, match="page 1 does not match"):
        code_signature_check(image)


def wine_path(path):
    """The path under Wine's Z: drive, which maps the Linux root."""
    return "Z:" + str(Path(path).resolve()).replace("/", "\\")


def trajectory(path):
    return np.genfromtxt(path, delimiter=",", names=True)


@pytest.fixture(scope="module")
def cosim_windows(tmp_path_factory):
    """A folder holding cosim.exe built for win64, and the ProcessPrng stub Wine 8 lacks."""
    build_fmus.toolchains(wine=True)
    folder = tmp_path_factory.mktemp("cosim_win64")
    built = build_fmus.cargo_build(PLATFORMS["win64"], ["fmi2_host"], bins=["cosim"])
    shutil.copy(built["x86_64-pc-windows-gnu"] / "cosim.exe", folder)
    stub = ROOT / "tests" / "wine"
    run(
        [
            "x86_64-w64-mingw32-gcc",
            "-O2",
            "-shared",
            "-o",
            str(folder / "bcryptprimitives.dll"),
            str(stub / "bcryptprimitives.c"),
            str(stub / "bcryptprimitives.def"),
            "-ladvapi32",
        ]
    )
    return folder


def test_win64_cosim_under_wine_matches_the_linux_run(cosim_windows, tmp_path):
    scenario = cosim.get_scenario()
    args = ["--scenario", scenario["name"]]
    # The workspace's feature set, as `cargo test --workspace --release` builds it: nothing to rebuild.
    run(["cargo", "build", "--release", "--workspace", "--bin", "cosim"], cwd=ROOT)
    linux_csv = tmp_path / "linux.csv"
    run(
        [
            str(build_fmus.target_dir() / "release" / "cosim"),
            *args,
            "--fmu-dir",
            str(build_fmus.FMU_DIR),
            "--scenarios",
            str(ROOT / "scripts" / "scenarios.toml"),
            "--csv",
            str(linux_csv),
        ]
    )
    windows_csv = tmp_path / "windows.csv"
    env = dict(os.environ, WINEDEBUG="-all", WINEPREFIX=str(ROOT / "target" / "wineprefix"))
    try:
        out = run(
            [
                WINE,
                str(cosim_windows / "cosim.exe"),
                *args,
                "--fmu-dir",
                wine_path(build_fmus.FMU_DIR),
                "--scenarios",
                wine_path(ROOT / "scripts" / "scenarios.toml"),
                "--csv",
                wine_path(windows_csv),
            ],
            env=env,
        )
    finally:
        subprocess.run([WINESERVER, "-k"], env=env, stderr=subprocess.DEVNULL)
    assert scenario["name"] in out, out
    lin, win = trajectory(linux_csv), trajectory(windows_csv)
    assert lin.shape == win.shape and lin.dtype.names == win.dtype.names
    chk_lin, chk_win = cosim.checks(lin, scenario), cosim.checks(win, scenario)
    assert chk_lin["converged"] and chk_win["converged"]
    assert chk_win["convergence_time"] == chk_lin["convergence_time"]
    assert chk_win["min_clearance"] >= 0 and chk_lin["min_clearance"] >= 0
    for key in ("infeasible_steps", "fallback_steps", "inexact_steps"):
        assert chk_win[key] == chk_lin[key], key
    states = ("theta1", "omega1", "theta2", "omega2", "u1", "u2")
    diff = max(float(np.max(np.abs(win[n] - lin[n]))) for n in states)
    print(f"largest state/command difference win64 (Wine) - linux64: {diff:.3g}")
    assert diff < 1e-6
