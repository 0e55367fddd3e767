"""Build and run the OctoMap baseline of ``gaze-nav-bench`` (``octomap_baseline.cpp``).

The ``cmeel-octomap`` wheel ships OctoMap's headers and shared libraries under
``<site-packages>/cmeel.prefix``; a system install (``liboctomap-dev``) works too. The small C++ program
next to this module is compiled once with the system C++ compiler (``$CXX``, else ``g++`` / ``c++`` /
``clang++``), linked with an rpath to the library directory, and cached in the bench cache directory
under a hash of its source, the compiler's version and the OctoMap prefix, so a later run only
recompiles when one of them changes.

Any missing piece (no compiler, no OctoMap, a failed build or run) raises :class:`BaselineUnavailableError`
with the reason, which the bench prints and writes to its JSON as ``"status": "unavailable"``.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import struct
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gaze_nav.geometry import matrix_to_quat

#: The C++ source, installed next to this module.
SOURCE = Path(__file__).with_name("octomap_baseline.cpp")
#: Header that marks an OctoMap install prefix.
_MARKER = Path("include") / "octomap" / "OcTree.h"
#: Compiler flags (part of the build cache key).
CXX_FLAGS = ("-O2", "-std=c++17", "-DNDEBUG")


class BaselineUnavailableError(RuntimeError):
    """The OctoMap baseline cannot be built or run here; the message says why."""


def find_octomap_prefix() -> Path:
    """The OctoMap install prefix: ``$GAZE_NAV_OCTOMAP_PREFIX``, a ``cmeel.prefix`` on ``sys.path``, or a
    system prefix. Raises :class:`BaselineUnavailableError` naming the wheel when none holds the headers."""
    candidates: list[Path] = []
    override = os.environ.get("GAZE_NAV_OCTOMAP_PREFIX")
    if override:
        candidates.append(Path(override))
    candidates += [Path(entry) / "cmeel.prefix" for entry in sys.path if entry]
    candidates += [Path(sys.prefix), Path("/usr/local"), Path("/usr")]
    for prefix in candidates:
        if (prefix / _MARKER).is_file() and _library_dir(prefix) is not None:
            return prefix
    raise BaselineUnavailableError(
        "OctoMap not found: install the 'cmeel-octomap' wheel (pip install cmeel-octomap) or "
        "liboctomap-dev, or set GAZE_NAV_OCTOMAP_PREFIX")


def _library_dir(prefix: Path) -> Path | None:
    """The directory holding ``liboctomap.so`` under ``prefix``, if any."""
    for lib in ("lib", "lib64", "lib/x86_64-linux-gnu", "lib/aarch64-linux-gnu"):
        if (prefix / lib / "liboctomap.so").exists():
            return prefix / lib
    return None


def find_compiler() -> str:
    """The C++ compiler: ``$CXX`` or the first of g++, c++, clang++ on PATH."""
    for name in (os.environ.get("CXX"), "g++", "c++", "clang++"):
        if name and shutil.which(name):
            return str(shutil.which(name))
    raise BaselineUnavailableError("no C++ compiler found (set CXX, or install g++)")


def build(cache_dir: Path) -> tuple[Path, Path]:
    """Compile the baseline program (cached); returns ``(binary, prefix)``.

    Raises:
        BaselineUnavailableError: no source, OctoMap or compiler, or the compilation failed (with its log).
    """
    if not SOURCE.is_file():
        raise BaselineUnavailableError(
            f"the baseline source {SOURCE.name} is not installed next to {__name__}")
    prefix = find_octomap_prefix()
    lib_dir = _library_dir(prefix)
    assert lib_dir is not None  # checked by find_octomap_prefix
    compiler = find_compiler()
    try:
        version = subprocess.run([compiler, "--version"], capture_output=True, text=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError) as error:
        raise BaselineUnavailableError(f"C++ compiler {compiler} does not run: {error}") from error
    key = hashlib.sha256()
    for part in (SOURCE.read_bytes(), compiler.encode(), version.encode(), str(prefix).encode(),
                 " ".join(CXX_FLAGS).encode()):
        key.update(part)
        key.update(b"\0")
    cache_dir.mkdir(parents=True, exist_ok=True)
    binary = cache_dir / f"octomap_baseline-{key.hexdigest()[:16]}"
    if binary.is_file() and os.access(binary, os.X_OK):
        return binary, prefix
    with tempfile.TemporaryDirectory(dir=cache_dir) as tmp:
        out = Path(tmp) / binary.name
        command = [compiler, *CXX_FLAGS, str(SOURCE), "-o", str(out), f"-I{prefix / 'include'}",
                   f"-L{lib_dir}", f"-Wl,-rpath,{lib_dir}", "-loctomap", "-loctomath"]
        try:
            done = subprocess.run(command, capture_output=True, text=True, timeout=300)
        except (OSError, subprocess.SubprocessError) as error:
            raise BaselineUnavailableError(f"compiling the OctoMap baseline failed: {error}") from error
        if done.returncode != 0:
            log = (done.stderr or done.stdout).strip().splitlines()[-5:]
            raise BaselineUnavailableError("compiling the OctoMap baseline failed: " + " | ".join(log))
        os.replace(out, binary)
    for stale in cache_dir.glob("octomap_baseline-*"):  # builds of older sources / compilers
        if stale != binary and stale.is_file():
            stale.unlink(missing_ok=True)
    return binary, prefix


def write_scans(path: Path, scans: Sequence[tuple[np.ndarray, np.ndarray]]) -> None:
    """Write ``(points (N,3) sensor frame [m], T_world_sensor (4,4))`` scans in the program's format."""
    with open(path, "wb") as out:
        out.write(b"GNPC" + struct.pack("<II", 1, len(scans)))
        for points, t_world_sensor in scans:
            qx, qy, qz, qw = matrix_to_quat(np.asarray(t_world_sensor)[:3, :3])
            tx, ty, tz = (float(v) for v in np.asarray(t_world_sensor)[:3, 3])
            xyz = np.ascontiguousarray(points, dtype="<f4").reshape(-1, 3)
            out.write(struct.pack("<7dQ", tx, ty, tz, qx, qy, qz, qw, len(xyz)))
            out.write(xyz.tobytes())


class OctomapSession:
    """A running baseline program: one OctoMap tree, timed insertions on request.

    Use as a context manager; :meth:`insert` returns the times of ``n`` more insertions (continuing the
    cycle through the scans), so the caller can interleave them with its own measurements.

    Raises:
        BaselineUnavailableError: the program cannot be built, started or fails (with its error output).
    """

    def __init__(self, scans: Sequence[tuple[np.ndarray, np.ndarray]], resolution_m: float,
                 max_range_m: float, warmup: int, cache_dir: Path, timeout_s: float = 120.0) -> None:
        self.binary, self.prefix = build(cache_dir)
        self._timeout_s = timeout_s
        self._tmp = tempfile.TemporaryDirectory(dir=cache_dir)
        scan_file = Path(self._tmp.name) / "scans.gnpc"
        write_scans(scan_file, scans)
        command = [str(self.binary), str(scan_file), repr(float(resolution_m)), repr(float(max_range_m)),
                   str(int(warmup))]
        try:
            self._proc = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                          stderr=subprocess.PIPE, text=True, bufsize=1)
        except OSError as error:
            self._tmp.cleanup()
            raise BaselineUnavailableError(f"running the OctoMap baseline failed: {error}") from error
        self._expect("ready")

    def __enter__(self) -> OctomapSession:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def _readline(self) -> str:
        line = self._proc.stdout.readline() if self._proc.stdout else ""
        if not line:
            self._proc.wait(timeout=self._timeout_s)
            stderr = self._proc.stderr.read() if self._proc.stderr else ""
            raise BaselineUnavailableError(
                f"the OctoMap baseline exited with {self._proc.returncode}: {stderr.strip()[-300:]}")
        return line.strip()

    def _expect(self, word: str) -> None:
        line = self._readline()
        if line != word:
            raise BaselineUnavailableError(f"the OctoMap baseline said {line!r}, expected {word!r}")

    def _command(self, text: str) -> list[str]:
        """Send one command; the answer's lines before ``ok``."""
        assert self._proc.stdin is not None
        try:
            self._proc.stdin.write(text + "\n")
            self._proc.stdin.flush()
        except BrokenPipeError as error:
            raise BaselineUnavailableError("the OctoMap baseline stopped unexpectedly") from error
        lines = []
        while (line := self._readline()) != "ok":
            lines.append(line)
        return lines

    def insert(self, n: int) -> np.ndarray:
        """Times [ms] of ``n`` more insertions."""
        lines = self._command(f"insert {int(n)}")
        times = [float(line.split()[1]) for line in lines if line.startswith("insert_ms ")]
        if len(times) != n:
            raise BaselineUnavailableError(f"the OctoMap baseline answered {lines[:2]} to 'insert {n}'")
        return np.array(times)

    def stats(self) -> dict[str, float]:
        """``points`` (mean per timed scan), ``leaf_nodes`` and ``memory_bytes`` of the tree now."""
        return {name: float(value) for name, value in (line.split() for line in self._command("stats"))}

    def close(self) -> None:
        """Stop the program and remove its scan file."""
        if self._proc.poll() is None:
            with contextlib.suppress(BrokenPipeError, OSError):
                assert self._proc.stdin is not None
                self._proc.stdin.write("quit\n")
                self._proc.stdin.close()
            try:
                self._proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        for stream in (self._proc.stdout, self._proc.stderr):
            if stream:
                stream.close()
        self._tmp.cleanup()

